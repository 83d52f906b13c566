"""gait_manager_node."""


def main():
    """The console script: the node, with a stop handled from the first instant."""
    from biped_core.processes import run
    return run("gait_manager_node.node:main")
