# The plant's state at one lockstep tick (simulator -> controller, gait manager).
# q and dq are in the model convention of docs/model.md (stance foot at the origin, swing
# hip at +W); when the left leg is the stance leg the world y axis is mirrored (eq. 6).
uint8 STANCE_RIGHT = 0
uint8 STANCE_LEFT = 1

std_msgs/Header header   # stamp: simulation time of the tick
uint32 run_id            # the run (set at each reset)
uint32 step_index        # the step being walked (1 = the first step after a reset)
uint8 stance_leg         # STANCE_RIGHT or STANCE_LEFT
bool step_start          # true on the first tick of a step
bool impact_settled      # true on the tick the step's impact has resolved at: the output of
                         # eq. (12) is built from this state (the first tick on the rigid
                         # engines; on MuJoCo's contact, the first after the old stance foot
                         # left the ground)
float64[8] q             # q1..q8 [rad]
float64[8] dq            # dq1..dq8 [rad/s]
float64 theta            # phase variable -q1 - q3/2 [rad]
