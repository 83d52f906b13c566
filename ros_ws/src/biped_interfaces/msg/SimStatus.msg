# The simulator's state. FALLEN, LOCKSTEP_TIMEOUT, STEP_LIMIT, FAULT and FOREIGN_TRAFFIC
# stop the simulation until a reset; CONSTRAINT_VIOLATED is reported once per constraint
# and step, and the run goes on (unless stop_on_violation); PAUSED waits for ~/resume.
uint8 IDLE = 0
uint8 RUNNING = 1
uint8 FALLEN = 2
uint8 CONSTRAINT_VIOLATED = 3
uint8 LOCKSTEP_TIMEOUT = 4
uint8 STEP_LIMIT = 5          # the configured number of steps was walked
uint8 PAUSED = 6              # stopped at a breakpoint impact, waiting for ~/resume
uint8 FAULT = 7               # a node gave up (biped_interfaces/Fault): the reason names it
uint8 FOREIGN_TRAFFIC = 8     # messages of another run on this domain: the runs are not apart

std_msgs/Header header        # stamp: simulation time
uint32 run_id                 # the run (0 before the first reset)
bool ended                    # true: the run has stopped (until the next reset)
uint8 status
string reason                 # human-readable cause (empty while RUNNING)
uint32 step_index
uint32 deadline_misses        # free-running: ticks of the run whose torque came late or not at all
