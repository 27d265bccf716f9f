"""Driver shim: executes SDAR dual-arm motions on two ur_robot_driver instances."""
