"""The console scripts of biped_bringup, each entered through ``biped_core.processes.run`` so
that a stop while its modules are imported is as clean as a later one."""
from biped_core.processes import run


def ros_cli():
    """``biped-ros``."""
    return run("biped_bringup.cli:main", 130, "biped-ros: interrupted", interrupt=True)


def recorder():
    """``biped_recorder``, a node: status 0 after any stop."""
    return run("biped_bringup.recorder:main")


def replay():
    """``biped_replay``: ``biped-ros replay``."""
    return run("biped_bringup.replay:main", 130, "biped_replay: interrupted", interrupt=True)
