# The SDAR dual-UR5e cell: the single source of the cell description.
# The URDF (Pinocchio, RViz) and the MJCF (MuJoCo) are generated from this file.
# Frame `table`: origin at the table centre on its surface, z up, +x from the left
# arm's base towards the right arm's base. SI units: m, rad, s, kg.

format: sdar-cell/1
name: sdar_dual_ur5e

arms:
  names: [left, right]
  # Pose of each arm's UR `base` frame (the frame of the DH parameters, as the
  # controller uses it) in the `table` frame. The arms face each other across x.
  bases:
    left:  {xyz: [-0.45, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    right: {xyz: [0.45, 0.0, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
  joint_suffixes: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint,
                   wrist_1_joint, wrist_2_joint, wrist_3_joint]
  # UR5e standard DH parameters [m, rad].
  dh:
    d: [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
    a: [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
    alpha: [1.5707963267948966, 0.0, 0.0, 1.5707963267948966, -1.5707963267948966, 0.0]
  limits:
    # Position limits [rad]; the elbow is kept to ±π as on real e-series arms.
    position_min: [-6.283185307179586, -6.283185307179586, -3.141592653589793,
                   -6.283185307179586, -6.283185307179586, -6.283185307179586]
    position_max: [6.283185307179586, 6.283185307179586, 3.141592653589793,
                   6.283185307179586, 6.283185307179586, 6.283185307179586]
    velocity: [3.141592653589793, 3.141592653589793, 3.141592653589793,
               3.141592653589793, 3.141592653589793, 3.141592653589793]
    # Planning limits (well inside the controller's): acceleration [rad/s^2], jerk [rad/s^3].
    acceleration: [6.0, 6.0, 6.0, 8.0, 8.0, 8.0]
    jerk: [60.0, 60.0, 60.0, 80.0, 80.0, 80.0]
    # Joint range used by the planners for the pan and wrist joints (subset of the above).
    planning_position_min: [-3.141592653589793, -3.141592653589793, -3.141592653589793,
                            -3.141592653589793, -3.141592653589793, -3.141592653589793]
    planning_position_max: [3.141592653589793, 0.0, 3.141592653589793,
                            3.141592653589793, 3.141592653589793, 3.141592653589793]
  # Link masses [kg] (UR5e datasheet), used by the MJCF.
  masses: [3.761, 8.058, 2.846, 1.37, 1.3, 0.365]
  # Collision capsules per link, in the DH frame of that link: [x0, y0, z0, x1, y1, z1, radius].
  # They enclose the real UR5e link shells with a few millimetres to spare.
  collision:
    base:     [[0.0, 0.0, 0.0, 0.0, 0.0, 0.09, 0.075]]
    shoulder: [[0.0, 0.0, -0.06, 0.0, 0.0, 0.07, 0.068]]
    upper_arm: [[0.0, 0.0, 0.135, -0.425, 0.0, 0.135, 0.058]]
    forearm:  [[0.0, 0.0, 0.02, -0.3922, 0.0, 0.02, 0.046]]
    wrist_1:  [[0.0, 0.0, -0.055, 0.0, 0.0, 0.045, 0.043]]
    wrist_2:  [[0.0, 0.0, -0.05, 0.0, 0.0, 0.045, 0.043]]
    wrist_3:  [[0.0, 0.0, -0.035, 0.0, 0.0, 0.0, 0.040]]
  # Named configurations (6 joints per arm, DH base frame) [rad]: home has the TCP 0.27 m
  # in front of the base, 0.30 m up, pointing down; retract 0.18 m in front, 0.42 m up
  # (outside the workspace). Found with the cell's IK (elbow up, wrist down branch).
  home: [2.6252, -2.2088, 2.0663, -1.4283, -1.5708, -2.0871]
  retract: [2.3077, -2.3666, 1.7719, -0.9762, -1.5708, -2.4047]

gripper:
  # Robotiq 2F-85 class parallel gripper on the tool flange (tool0, z out of the flange).
  max_opening: 0.085          # [m] between finger pads
  finger_clearance: 0.006     # [m] free space each side when approaching an object
  tcp_offset: [0.0, 0.0, 0.16]  # TCP in tool0 [m]: between the finger pads
  body: {length: 0.12, radius: 0.045}          # palm/housing cylinder from the flange [m]
  finger: {length: 0.045, width: 0.022, thickness: 0.012}  # each finger pad box [m]
  mass: 0.925                 # [kg]
  # Gripper joint: finger travel per side [m], 0 = open (opening = max_opening - 2 * q).
  joint_suffix: gripper_finger_joint
  joint_range: [0.0, 0.0425]
  max_speed: 0.15             # [m/s] finger speed

table:
  size: [1.4, 0.9, 0.05]      # [m] x, y, thickness (top surface at z = 0)
  friction: 0.6

# Rectangle in the `table` frame where objects may lie (both arms reach all of it
# with top-down grasps, see test_workspace_reachability).
workspace:
  x: [-0.22, 0.22]
  y: [-0.27, 0.27]

objects:
  clearance: 0.004            # [m] minimum gap between footprints
  min_grasp_width: 0.015      # [m]
  min_height: 0.03            # [m]
  max_height: 0.10            # [m]
  density: 500.0              # [kg/m^3] (wood), for the simulation
  friction: 0.8

# Grasp and motion constants shared by the planner and the checker.
motion:
  approach_height: 0.08       # [m] above the grasp pose before the vertical descent
  lift_height: 0.10           # [m] above the table surface when carrying
  grasp_depth: 0.02           # [m] below an object's top where the finger pads close (capped at mid-height)
