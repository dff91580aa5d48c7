"""INTECO 3D lab crane: point-to-point move (0.2 m, 0.15 m) in still air."""

from _compare import compare

from mpc.crane import scenarios

if __name__ == "__main__":
    compare(scenarios.inteco())
