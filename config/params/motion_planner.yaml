# motion_planner_node parameters (defaults).
motion_planner:
  ros__parameters:
    cell_file: ""
    approach_angles: [0.0, 0.3, 0.6]
    buffer_candidates: 6
    ompl_checks: 30000
    ompl_timeout: 10.0
    collision_margin: 0.003
    together_tries: 6
    blend: true
    gripper_settle: 0.3
