import sys


def main() -> None:
    sys.exit("controller_node: not implemented yet")
