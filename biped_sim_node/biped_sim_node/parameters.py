"""The parameters of biped_sim_node: (name, default, description). The node declares them
from this table; config/biped_sim_node.yaml lists the same defaults (a test checks it)."""

PARAMETERS = (
    ("params_file", "", "robot parameter file ('' = shipped robot.yaml)"),
    ("library_file", "", "gait library ('' = shipped library): the initial states and step "
                         "times a reset names"),
    ("gait", "gait2", "gait to start on"),
    ("velocity_perturbation", [0.0], "added to dq3..dq8 (6 values) or dq1..dq8 (8); [0.0]: none"),
    ("autostart", True, "start walking once the other nodes are matched"),
    ("lockstep", True, "true: each tick waits for its torque (bit-exact); false: free-running "
                       "on the wall clock, holding the latest torque received"),
    ("lockstep_timeout", 5.0, "wall seconds to wait for a torque [s]"),
    ("match_timeout", 5.0, "wall seconds a reset waits for DDS to match the lockstep topics [s]"),
    ("readers", 1, "readers of the state and the impacts a reset waits for: the controller, and "
                   "the recorder when one records, which must read the markers too (a run it "
                   "missed the start of is lost)"),
    ("max_steps", 0, "stop after this many steps (0: no limit)"),
    ("breakpoints", [0], "pause before publishing these impacts, until ~/resume (0: none)"),
    ("joint_state_every", 10, "publish /joint_states every n ticks"),
    ("clock_every", 10, "publish /clock every n ticks (and at every step start)"),
    ("markers_every", 25, "publish /biped/markers every n ticks (25: 40 Hz at 1 kHz)"),
    ("footprints_kept", 100, "footprints repeated in each impact's /biped/markers (the latest)"),
    ("stop_on_violation", False, "stop the run at the first broken physical constraint"),
    ("max_push_impulse", 5.0, "largest |impulse| ~/push accepts [N s]"),
    ("control_rate", 0.0, "tick rate [Hz] (0: the parameter file's)"),
    ("stats_file", "", "write the run's wall-clock timing statistics (JSON) here when it ends"),
    ("engine", "rigid", "what integrates the plant: rigid | mujoco | mujoco-pinned"),
    ("plant_params", "", "the plant's own robot: a robot.yaml overlay ('' = the design model)"),
    ("torque_delay_ticks", 0, "the plant applies the torque command of this many ticks ago"),
    ("saturate_torque", False, "the actuators clip each torque to limits.torque, counted"),
)
