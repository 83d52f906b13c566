"""The log: the recorder (a node), the format it writes (``logformat``) and the replay."""


def recorder():
    """The ``biped_recorder`` console script: the node, with a stop handled from the first
    instant (status 0 after any stop)."""
    from biped_core.processes import run
    return run("biped_bringup.log.recorder:main")
