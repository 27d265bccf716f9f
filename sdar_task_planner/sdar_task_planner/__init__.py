"""SDAR-T: the dependency-driven dual-arm task planner (core has no ROS imports)."""
