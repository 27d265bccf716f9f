# A gripper command at a time within a trajectory.

uint8 OPEN=0
uint8 CLOSE=1

# Time from the trajectory's start [s].
builtin_interfaces/Duration time_from_start
# "left" or "right".
string arm
uint8 action
# Object grasped or released.
int32 object_id
# Finger opening after the command [m]: the pre-grasp width for OPEN before a pick,
# the object's width for CLOSE.
float64 opening
