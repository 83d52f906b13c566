# One impact: the end of a step (simulator -> gait manager, recorder). step_index 0 is the
# reset: its pre_impact_state is the initial state x-_0 and step 1 starts at Delta(x-_0).
std_msgs/Header header       # stamp: simulation time of the impact
uint32 step_index            # the step that ended
string gait                  # gait the step was walked under
uint8 mode                   # StepCommand.MODE_* the step was walked under
uint8 stance_leg_before      # HybridState.STANCE_*
uint8 stance_leg_after
float64[16] pre_impact_state   # x- = [q, dq] [rad, rad/s]
float64[16] post_impact_state  # x+ = Delta(x-) of eq. (7), model convention
float64 step_length          # swing-foot x at impact [m]
float64 step_width           # |swing-foot y| at impact [m]
float64 step_duration        # [s]
float64[4] impulse           # [Fx, Fy, Fz, Mz] on the swing foot [N s, N s, N s, N m s]
float64 peak_torque          # max |u| over the step [N m]
float64 min_normal_force     # over the step [N]
float64 max_friction_ratio   # max |F_t| / F_n over the step
float64 kinetic_energy_ratio # after / before the impact
float64 liftoff_velocity     # vertical velocity of the new swing foot after impact [m/s]
