"""biped_core: the ROS-free mathematics of the gait-transition controller.

Modules, one idea each: ``params`` (parameter file), ``model`` (kinematics, dynamics,
impact), ``bezier`` (virtual-constraint profiles), ``control`` (outputs and the
input-output linearizing controller), ``hybrid`` (step simulation), ``poincare``
(Poincare map, fixed points, Jacobians), ``gains`` (DLQR, Algorithm 1), ``transition``
(xi optimization), ``gait_design`` (periodic gaits, library build), ``library`` (the gait
library file), ``supervisor`` (step-to-step decisions and walking).
"""
__version__ = "0.1.0"
