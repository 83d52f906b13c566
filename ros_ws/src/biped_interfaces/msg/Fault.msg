# A node that cannot do its part of a run says so (controller, gait manager -> simulator,
# launcher). The simulator ends the run with SimStatus.FAULT and this reason.
std_msgs/Header header       # stamp: simulation time of the step concerned
uint32 run_id                # the run it concerns
string node                  # the node that gives up
uint32 step_index
string reason                # one line
