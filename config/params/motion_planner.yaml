# motion_planner_node parameters (defaults).
motion_planner:
  ros__parameters:
    cell_file: ""
    approach_angles: [0.0, 0.3, 0.6]
    buffer_candidates: 6
    ompl_timeout: 1.0
    collision_margin: 0.003
    together_budget: 1.5
    blend: true
    gripper_settle: 0.3
