# What one arm does in a planned dual-arm motion.

# Object moved; ArmTask.NO_OBJECT when the arm does not move an object.
int32 object_id
# Pose the object is picked from and placed at, `table` frame.
geometry_msgs/Pose2D from_pose
geometry_msgs/Pose2D to_pose
# True when to_pose is a buffer.
bool to_buffer
Grasp grasp
