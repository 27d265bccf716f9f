# One single-arm move of SDAR-T's searched fewest-actions order (TaskPlan.order).

int32 NO_SWAP=-1

int32 object_id
# True: the move takes the object to a buffer; false: to its goal.
bool to_buffer
# The other object of a dual-arm swap this move is half of, or NO_SWAP. The two halves
# follow each other in the order.
int32 swap_with
