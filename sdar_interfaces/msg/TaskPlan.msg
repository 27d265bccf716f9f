# SDAR-T output for the next step (paper Alg. 1).

uint8 GRIPPER_NONE=0
uint8 GRIPPER_OPEN=1
uint8 GRIPPER_CLOSE=2

# Candidate sub-tasks, best first. SDAR-M picks one and falls through to the next on failure.
SubTask[] candidates
# Gripper action each arm executes after reaching its target (GRIPPER_*).
uint8 left_gripper_action
uint8 right_gripper_action
# True when at least one candidate sends an object to a buffer.
bool need_buffer
# The fewest-actions order SDAR-T searched from this table in its grasp-room model (empty:
# no order was searched or found). SDAR-M tries the first `keeping` candidates first
# (they cost no action beyond the order) and keeps only buffer poses that leave the rest
# of the order possible.
OrderMove[] order
uint32 keeping
