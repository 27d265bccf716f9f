# task_planner_node parameters (defaults).
task_planner:
  ros__parameters:
    cell_file: ""
    max_candidates: 12
    position_tolerance: 0.001
    angle_tolerance: 0.01
    mfvs_exact_limit: 20
    output_dir: sdar_plans
    service_timeout: 30.0
    observe_timeout: 10.0
    max_steps: 200
    execution_position_tolerance: 0.01
    execution_angle_tolerance: 0.05
    execution_joint_tolerance: 0.001
    execution_silence_timeout: 15.0
    observe_settle: 0.3
