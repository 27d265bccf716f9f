# One rigid object lying on the table.

uint8 BOX=0
uint8 CYLINDER=1

# Object id, unique within an arrangement.
uint32 id
# Shape: BOX or CYLINDER.
uint8 shape
# Size [m]. BOX: [x, y, z] extents in the object frame; CYLINDER: [diameter, diameter, height].
float64[3] size
# SE(2) pose in the `table` frame: x, y [m], theta [rad] about +z.
geometry_msgs/Pose2D pose
