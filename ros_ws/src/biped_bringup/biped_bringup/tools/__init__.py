"""The operator's tools: the launcher, scenarios, domains, the ROS benchmarks and the
``biped-ros`` command."""


def ros_cli():
    """The ``biped-ros`` console script, entered through ``biped_core.processes.run`` so that a
    stop while its modules are imported is as clean as a later one."""
    from biped_core.processes import run
    return run("biped_bringup.tools.cli:main", 130, "biped-ros: interrupted", interrupt=True)
