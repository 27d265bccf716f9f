# What one arm does in a sub-task.

uint8 PICK_AND_PLACE=0   # move object_id from its current pose to its goal (or a buffer)
uint8 IDLE=1             # stay where it is
uint8 RETRACT=2          # go to the retract configuration

int32 NO_OBJECT=-1

uint8 action
# Object moved by this arm; NO_OBJECT unless action is PICK_AND_PLACE.
int32 object_id
# True when the object goes to a buffer pose (chosen by SDAR-M) instead of its goal.
bool to_buffer
