"""SDAR-M: the dual-UR5e cell model and the synchronous dual-arm motion planner (no ROS)."""
