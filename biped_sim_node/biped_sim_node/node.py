import sys


def main() -> None:
    sys.exit("biped_sim_node: not implemented yet")
