# Quality and cost of a rearrangement plan (see the sdar-plan/1 format).

uint32 actions              # pick-and-place actions summed over both arms
uint32 action_lower_bound   # number of objects not at their goal at the start
uint32 single_arm_actions   # optimal single-arm action count n_moved + |MFVS|
bool single_arm_actions_exact
uint32 steps                # dual-arm steps
uint32 step_lower_bound     # T_LB = ceil((n_moved + s3) / 2)
float64 makespan_s          # summed trajectory durations [s]
float64 plan_time_s         # total planning wall time [s]
float64 ik_time_s           # of which batched IK for sub-task selection [s]
float64 motion_time_s       # of which motion planning and timing [s]
float64 execution_time_s    # wall time executing through the driver shim (EXECUTE) [s]
uint32 synchronous_steps
uint32 untangled_steps
uint32 sequential_steps
