# A planned dual-arm step: one 12-DoF trajectory for both arms plus gripper events.

uint8 SYNCHRONOUS=0   # both arms in one synchronous plan
uint8 UNTANGLED=1     # arms first moved apart by ARMUNTANGLE, then planned again
uint8 SEQUENTIAL=2    # one arm at a time while the other retracts
# Each arm on its own timeline (sdar-timelines/1): a gripper event needs only its own arm
# at rest, the other arm may move meanwhile; the driver shim runs each arm's part on its
# own driver and coordinates them (see README, "Asynchronous plans").
uint8 ASYNCHRONOUS=3

# Joint names left_* then right_* (12); positions [rad], velocities [rad/s],
# accelerations [rad/s^2]; time_from_start relative to the start of the step.
trajectory_msgs/JointTrajectory trajectory
GripperEvent[] gripper_events
# The candidate that was chosen.
SubTask sub_task
ArmMotion left
ArmMotion right
uint8 mode
