# The state SDAR-T keeps for one arm between steps (paper Alg. 1).

uint8 TO_START=0   # the arm heads to the start pose of its assigned object (to pick it)
uint8 TO_GOAL=1    # the arm holds its object and heads to the object's target (to place it)

uint8 GRIPPER_OPEN=0
uint8 GRIPPER_CLOSED=1

int32 NO_OBJECT=-1

# Arm name: "left" or "right".
string arm
# Execution stage: TO_START or TO_GOAL.
uint8 stage
# Gripper state: GRIPPER_OPEN or GRIPPER_CLOSED.
uint8 gripper
# Id of the object held (TO_GOAL) or assigned (TO_START); NO_OBJECT when none.
int32 object_id
# Grasp approach angle from vertical [rad] of the current grasp (0 = top-down).
float64 grasp_angle
# Grasp yaw about the table's +z axis [rad], `table` frame.
float64 grasp_yaw
# True when the held object is going to (or sits at) a buffer rather than its goal.
bool to_buffer
