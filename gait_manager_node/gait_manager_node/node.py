import sys


def main() -> None:
    sys.exit("gait_manager_node: not implemented yet")
