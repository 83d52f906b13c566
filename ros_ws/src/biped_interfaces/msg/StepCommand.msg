# What one step walks under (gait manager -> controller). Sent before the step starts;
# the controller answers the step's first tick only once it has this.
uint8 MODE_EVENT = 0        # event-based output, eq. (12), beta from the gain policy
uint8 MODE_TRANSITION = 1   # transition output, eq. (23), with xi
uint8 MODE_NOMINAL = 2      # the target gait's fixed h_d, eq. (8) (naive-switch baseline)

std_msgs/Header header      # stamp: the stamp of the impact that starts the step
uint32 run_id               # the run_id of that impact
uint32 step_index           # the step this command applies to
string gait                 # gait aimed at
uint8 mode
uint8 gain_index            # n_k of Algorithm 1 (0: no feedback)
float64[6] beta             # eq. (15) [rad] (MODE_EVENT)
float64[6] xi               # eq. (24) [rad] (MODE_TRANSITION)
float64[16] desired_final_state      # x- the output leads to
bool has_h_start            # true: h starts at h_start; false: at the step's actual x+
float64[16] h_start         # (x+)_2 for MODE_TRANSITION, (x+) of the gait for MODE_NOMINAL
float64 error_norm          # ||x_{k-1} - x_ref|| of the gait aimed at
