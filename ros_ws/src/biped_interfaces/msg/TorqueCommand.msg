# The torque that answers one HybridState (controller -> simulator), held for one tick.
std_msgs/Header header   # stamp: the stamp of the HybridState it answers
uint32 run_id            # the run_id of the HybridState it answers
uint32 step_index
float64[6] effort        # u for q3..q8 [N m]
