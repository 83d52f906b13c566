# What the simulated plant is, published at every reset (simulator -> anyone, latched): the
# engine that integrates it and every parameter in which it may differ from the design
# model the controller and the gait manager use (those never read this).
std_msgs/Header header        # stamp: simulation time of the reset
uint32 run_id
string engine                 # rigid | mujoco | mujoco-pinned
string[] names                # g, L1, L2, W, L3, m1, m2, m3, mu
float64[] plant_values        # the plant's
float64[] design_values       # the design model's (the parameter file's)
uint32 torque_delay_ticks     # the command of this many ticks ago acts
bool saturate                 # torques clipped to the limit, counted
bool lockstep                 # false: free-running on the wall clock
string plant_params           # the overlay file the plant's values came from ('' : none)
