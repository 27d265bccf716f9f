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
  # Joint origins in ur_description's convention (ur_calibration's kinematics YAML, the
  # format of ur_description's config/ur5e/default_kinematics.yaml): per arm a file path
  # (relative to this file), or "" for the nominal kinematics of the DH parameters above.
  # FK, collision and the URDF use it; IK is closed-form on the nominal DH, then refined
  # numerically on this chain.
  kinematics: {left: "", right: ""}
  # The manufacturer's collision mesh of each link (sdar_description/meshes/...) and where
  # it sits in the link's frame: ur_description's ur_macro.xacro <collision><origin>
  # (shoulder_offset 0.138 and elbow_offset 0.007 from physical_parameters.yaml, wrist
  # visual_offset from visual_parameters.yaml; tag 2.4.5).
  meshes:
    base_link_inertia: {file: ur5e/collision/base.stl, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
    shoulder_link: {file: ur5e/collision/shoulder.stl, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 3.141592653589793]}
    upper_arm_link: {file: ur5e/collision/upperarm.stl, xyz: [0.0, 0.0, 0.138], rpy: [1.5707963267948966, 0.0, -1.5707963267948966]}
    forearm_link: {file: ur5e/collision/forearm.stl, xyz: [0.0, 0.0, 0.007], rpy: [1.5707963267948966, 0.0, -1.5707963267948966]}
    wrist_1_link: {file: ur5e/collision/wrist1.stl, xyz: [0.0, 0.0, -0.127], rpy: [1.5707963267948966, 0.0, 0.0]}
    wrist_2_link: {file: ur5e/collision/wrist2.stl, xyz: [0.0, 0.0, -0.0997], rpy: [0.0, 0.0, 0.0]}
    wrist_3_link: {file: ur5e/collision/wrist3.stl, xyz: [0.0, 0.0, -0.0989], rpy: [1.5707963267948966, 0.0, 0.0]}
  # Collision capsules [x0, y0, z0, x1, y1, z1, radius] [m]. Frame convention, for every
  # capsule of the cell: the frame of the link it is listed under (ur_description's link
  # frames, without the tf_prefix). Fitted to the meshes above by
  # sdar_description/tools/fit_collision.py; test_enclosure proves every mesh vertex lies
  # inside with at least 3 mm to spare.
  # BEGIN fitted arm capsules (written by sdar_description/tools/fit_collision.py)
  collision:
    # Rows [m, rad] in the link's frame: capsule [x0, y0, z0, x1, y1, z1, radius];
    # box [cx, cy, cz, roll, pitch, yaw, sx, sy, sz] (centre, URDF rpy, full sizes).
    base_link_inertia:
      - [0.0, 0.0, 0.0377, 0.0, 0.0, 0.0377, 0.088]
    shoulder_link:
      - [0.0, -0.0073, -0.0108, 0.0, -0.0133, -0.0005, 0.0878]
    upper_arm_link:
      - [-0.4249, 0.0, 0.0962, -0.0021, 0.0, 0.102, 0.0717]
      - [-0.4247, 0.0, 0.1605, 0.0006, 0.0, 0.1604, 0.0704]
    forearm_link:
      - [0.0008, 0.0, 0.0279, -0.387, 0.001, 0.0091, 0.0699]
    wrist_1_link:
      - [0.0, -0.0001, -0.0375, 0.0, -0.0167, -0.0008, 0.0559]
      - [0.0001, 0.0387, -0.0232, 0.0, 0.0289, 0.0043, 0.0438]
    wrist_2_link:
      - [0.0001, -0.0078, -0.0034, -0.0002, 0.0117, -0.0025, 0.0607]
    wrist_3_link:
      - [-0.0003, -0.0008, -0.0271, -0.0003, -0.0008, -0.0271, 0.0468]
  # END fitted arm capsules
  # Named configurations (6 joints per arm, DH base frame) [rad]: home has the TCP 0.27 m
  # in front of the base, 0.30 m up, pointing down; retract 0.18 m in front, 0.42 m up
  # (outside the workspace). Found with the cell's IK (elbow up, wrist down branch).
  home: [2.6252, -2.2088, 2.0663, -1.4283, -1.5708, -2.0871]
  retract: [2.3077, -2.3666, 1.7719, -0.9762, -1.5708, -2.4047]

gripper:
  # Robotiq 2F-85 on a UR coupling at tool0 (robotiq_description, PickNik
  # ros2_robotiq_gripper 3b6cf8f; Robotiq 2F-85 instruction manual). Link names are
  # robotiq_description's (with the arm's tf_prefix); the linkage is the xacro's.
  model: robotiq_2f85
  max_opening: 0.085          # [m] between finger pads, fully open (datasheet stroke)
  finger_clearance: 0.008     # [m] each pad face from the object before closing (>= pad model inset + planning margin + 1 mm, see test_grasps)
  tcp_offset: [0.0004, 0.0, 0.1532]  # TCP in tool0 [m]: the pinch point at a 40 mm grasp (knuckle 0.4484)
  mass: 0.925                 # [kg] (datasheet)
  # /joint_states finger joint: travel of each pad [m], 0 = open (opening = max_opening - 2 q).
  joint_suffix: gripper_finger_joint
  joint_range: [0.0, 0.0425]
  max_speed: 0.075            # [m/s] speed of each pad: the opening changes at 0.150 m/s at full speed (datasheet 20-150 mm/s; Robotiq's driver, robotiq_2f_85_macro.urdf.xacro: gripper_max_speed 0.150, gripper_speed_multiplier 1.0)
  # How the gripper sits on tool0: the coupling (ur_to_robotiq_link) at tool0, turned so that
  # the fingers close along tool0's y axis; robotiq_85_base_link on top of the coupling.
  mount: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 1.5707963267948966]}
  base_offset: [0.0, 0.0, 0.011]  # robotiq_85_base_link in ur_to_robotiq_link [m] (coupling thickness)
  # The linkage of robotiq_2f_85_macro.urdf.xacro: each moving link turns about `axis` by
  # `mimic` x the knuckle angle (robotiq_85_left_knuckle_joint, [0, knuckle_max] rad).
  knuckle_max: 0.8
  linkage:
    robotiq_85_left_knuckle_link: {parent: robotiq_85_base_link, xyz: [0.03060114, 0.0, 0.05490452], axis: [0.0, -1.0, 0.0], mimic: 1.0}
    robotiq_85_right_knuckle_link: {parent: robotiq_85_base_link, xyz: [-0.03060114, 0.0, 0.05490452], axis: [0.0, -1.0, 0.0], mimic: -1.0}
    robotiq_85_left_finger_link: {parent: robotiq_85_left_knuckle_link, xyz: [0.03152616, 0.0, -0.00376347], axis: [0.0, 0.0, 0.0], mimic: 0.0}
    robotiq_85_right_finger_link: {parent: robotiq_85_right_knuckle_link, xyz: [-0.03152616, 0.0, -0.00376347], axis: [0.0, 0.0, 0.0], mimic: 0.0}
    robotiq_85_left_inner_knuckle_link: {parent: robotiq_85_base_link, xyz: [0.0127, 0.0, 0.06142], axis: [0.0, -1.0, 0.0], mimic: 1.0}
    robotiq_85_right_inner_knuckle_link: {parent: robotiq_85_base_link, xyz: [-0.0127, 0.0, 0.06142], axis: [0.0, -1.0, 0.0], mimic: -1.0}
    robotiq_85_left_finger_tip_link: {parent: robotiq_85_left_finger_link, xyz: [0.00563134, 0.0, 0.04718515], axis: [0.0, -1.0, 0.0], mimic: -1.0}
    robotiq_85_right_finger_tip_link: {parent: robotiq_85_right_finger_link, xyz: [-0.00563134, 0.0, 0.04718515], axis: [0.0, -1.0, 0.0], mimic: 1.0}
  # Meshes (robotiq_description meshes/collision/2f_85, identity in their link frames).
  meshes:
    ur_to_robotiq_link: {file: robotiq_2f85/collision/ur_to_robotiq_adapter.stl, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    robotiq_85_base_link: {file: robotiq_2f85/collision/robotiq_base.stl, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    robotiq_85_left_knuckle_link: {file: robotiq_2f85/collision/left_knuckle.stl, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    robotiq_85_right_knuckle_link: {file: robotiq_2f85/collision/right_knuckle.stl, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    robotiq_85_left_finger_link: {file: robotiq_2f85/collision/left_finger.stl, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    robotiq_85_right_finger_link: {file: robotiq_2f85/collision/right_finger.stl, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    robotiq_85_left_inner_knuckle_link: {file: robotiq_2f85/collision/left_inner_knuckle.stl, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    robotiq_85_right_inner_knuckle_link: {file: robotiq_2f85/collision/right_inner_knuckle.stl, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    robotiq_85_left_finger_tip_link: {file: robotiq_2f85/collision/left_finger_tip.stl, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
    robotiq_85_right_finger_tip_link: {file: robotiq_2f85/collision/right_finger_tip.stl, xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
  # The left finger tip's pad, in robotiq_85_left_finger_tip_link: centre of the contact
  # face [m], inward normal, size [m] (width along the tip's y, length along the finger).
  # The right tip is its mirror image in x (measured 0.85 mm apart in y; the mean is kept).
  pad: {centre: [-0.02526, -0.00037, 0.03202], normal: [-1.0, 0.0, 0.0], size: [0.022, 0.038]}
  # BEGIN fitted gripper capsules (written by sdar_description/tools/fit_collision.py)
  collision:
    # Rows [m, rad] in the link's frame: capsule [x0, y0, z0, x1, y1, z1, radius];
    # box [cx, cy, cz, roll, pitch, yaw, sx, sy, sz] (centre, URDF rpy, full sizes).
    ur_to_robotiq_link:
      - [0.0, 0.0, 0.0054, 0.0, 0.0, 0.0, 0.0821, 0.0821, 0.024]
    robotiq_85_base_link:
      - [-0.0001, 0.0, 0.0243, -0.0001, 0.0, 0.0503, 0.0468]
    robotiq_85_left_knuckle_link:
      - [0.0024, 0.0005, 0.0009, 0.0302, 0.0, 0.0, 0.0147]
    robotiq_85_right_knuckle_link:
      - [-0.0022, 0.0003, 0.0012, -0.0305, 0.0002, 0.0001, 0.0145]
    robotiq_85_left_finger_link:
      - [-0.0004, -0.0008, 0.024, 0.0, 0.1188, 0.0, 0.0307, 0.0343, 0.0666]
    robotiq_85_right_finger_link:
      - [0.0004, 0.0, 0.024, 0.0, -0.1188, 0.0, 0.0307, 0.0343, 0.0666]
    robotiq_85_left_inner_knuckle_link:
      - [0.0186, 0.0002, 0.0217, 0.0, 0.7078, 0.0, 0.0191, 0.0421, 0.0762]
    robotiq_85_right_inner_knuckle_link:
      - [-0.0186, 0.0001, 0.0217, 0.0, -0.7078, 0.0, 0.0191, 0.0421, 0.0762]
    robotiq_85_left_finger_tip_link:
      - [-0.0097, -0.0008, 0.0225, 0.0, 0.0, 0.0, 0.0384, 0.0341, 0.0641]
    robotiq_85_right_finger_tip_link:
      - [0.0097, 0.0001, 0.0225, 0.0, 0.0, 0.0, 0.0384, 0.0342, 0.0641]
  # END fitted gripper capsules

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
