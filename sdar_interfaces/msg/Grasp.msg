# A grasp of an object by a two-finger gripper.

# Approach angle of the gripper axis from vertical [rad]; 0 = top-down.
float64 approach_angle
# Yaw of the finger-closing direction about the table's +z axis [rad], `table` frame.
float64 yaw
# Finger opening commanded before closing [m].
float64 opening
# TCP pose at the grasp, `table` frame.
geometry_msgs/Pose tcp_pose
