# The simulator's state. FALLEN, LOCKSTEP_TIMEOUT and STEP_LIMIT stop the simulation until
# a reset; CONSTRAINT_VIOLATED is reported and the run goes on (unless stop_on_violation);
# PAUSED waits for ~/resume.
uint8 IDLE = 0
uint8 RUNNING = 1
uint8 FALLEN = 2
uint8 CONSTRAINT_VIOLATED = 3
uint8 LOCKSTEP_TIMEOUT = 4
uint8 STEP_LIMIT = 5          # the configured number of steps was walked
uint8 PAUSED = 6              # stopped at a breakpoint impact, waiting for ~/resume

std_msgs/Header header        # stamp: simulation time
uint8 status
string reason                 # human-readable cause (empty while RUNNING)
uint32 step_index
