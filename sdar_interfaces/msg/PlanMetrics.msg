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
# Actions of SDAR-T's order searched from the start table (-1: no order was searched),
# and the actions beyond it by reason (parallel arrays; on success they add up to
# actions - searched_actions): no_grasp_at_start, no_grasp_at_goal, no_buffer, reach,
# no_synchronous_pair, progress, buffer_pose, order_search (may be negative), make_room,
# progress_excused, single_arm_fallback, unattributed.
int32 searched_actions
string[] added_reasons
int32[] added_actions
