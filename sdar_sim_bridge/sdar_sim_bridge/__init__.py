"""MuJoCo simulation of the SDAR cell (the core in scene.py imports no ROS)."""
