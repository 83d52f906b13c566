# One impact: the end of a step (simulator -> gait manager, recorder), with what the plant
# knows of the step. step_index 0 is the reset: its pre_impact_state is the initial state
# x-_0 and step 1 starts at Delta(x-_0). Which gait and mode a step walked under is what
# the gait manager's StepCommand of that step index says.
std_msgs/Header header       # stamp: simulation time of the impact
uint32 run_id                # the run (set at each reset); messages of other runs are dropped
uint32 step_index            # the step that ended
string reset_gait            # step 0: the gait the reset named (its initial condition)
uint8 stance_leg_before      # HybridState.STANCE_*
uint8 stance_leg_after
float64[16] pre_impact_state   # x- = [q, dq] [rad, rad/s]
float64[16] post_impact_state  # x+ = Delta(x-) of eq. (7), model convention
float64 step_length          # swing-foot x at impact [m]
float64 step_width           # |swing-foot y| at impact [m]
float64 step_duration        # [s]
float64[4] impulse           # [Fx, Fy, Fz, Mz] on the swing foot [N s, N s, N s, N m s]
float64 kinetic_energy_ratio # after / before the impact
float64 liftoff_velocity     # vertical velocity of the new swing foot after impact [m/s]
# The step's physical margins (biped_core.constraints): each the extreme over the step.
float64 peak_torque          # max |u_i| [N m]
float64 min_normal_force     # [N]
float64 max_friction_ratio   # max |F_t| / F_n where F_n > 0
float64 min_swing_height     # lowest swing-foot height between lift-off and touchdown [m]
float64 min_theta_dot        # [rad/s]
string[] violations          # the physical constraints the step broke, one line each
# What the plant's engine measures beyond the model (MuJoCo's contact; NaN where it does
# not measure them): the stance foot's slide and turn over the step, and the impact that
# began the step, which MuJoCo resolves during it: its duration (touchdown to lift-off),
# the lift-off velocity, and the state there in the step's convention.
float64 stance_slip          # [m]
float64 stance_yaw           # [rad]
float64 impact_duration      # [s]
float64 start_liftoff_velocity   # [m/s]
float64[] settled_state      # 16 values, or empty
uint32 saturated_ticks       # ticks of the step whose torque the actuators clipped
uint32 deadline_misses       # free-running ticks of the step whose torque came late or not at all
