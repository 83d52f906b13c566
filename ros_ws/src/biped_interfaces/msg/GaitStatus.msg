# The gait manager's state, published after every impact and every request.
uint8 PHASE_WALKING = 0      # on a gait, no transition under way
uint8 PHASE_WAITING = 1      # a transition is accepted, waiting for convergence to start
uint8 PHASE_CONVERGING = 2   # transition step walked, converging to the next gait

std_msgs/Header header
uint32 run_id                # the run it describes
uint32 step_index            # the next step to be walked
string current_gait
string target_gait
uint8 phase
string[] plan                # gaits still to visit, in order (multi-hop transitions)
string gain_policy           # adaptive | K1..K4 | none
uint8 gain_index             # n_k
uint8 step_mode              # StepCommand.MODE_* of the step about to be walked
float64 error_norm           # ||x_k - x*|| [rad, rad/s]
float64 step_change          # ||x_k - x_{k-1}|| (inf at the start of a run)
bool converged               # converged in the manager's sense: error_norm below the tolerance,
                             # or, on a plant with an orbit of its own, step_change
