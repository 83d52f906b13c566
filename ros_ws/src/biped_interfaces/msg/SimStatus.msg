# The simulator's state. Anything but RUNNING stops the simulation until a reset.
uint8 IDLE = 0
uint8 RUNNING = 1
uint8 FALLEN = 2
uint8 CONSTRAINT_VIOLATED = 3
uint8 LOCKSTEP_TIMEOUT = 4
uint8 STEP_LIMIT = 5          # the configured number of steps was walked

std_msgs/Header header        # stamp: simulation time
uint8 status
string reason                 # human-readable cause (empty while RUNNING)
uint32 step_index
