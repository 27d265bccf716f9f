# A set of objects on the table. header.frame_id is `table`; header.stamp is when it was observed
# (zero for an arrangement that was not observed, e.g. a goal).
std_msgs/Header header
Object[] objects
