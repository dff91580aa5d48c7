"""Hold the hook over the origin while the wind oscillates at the pendulum's resonance."""

from _compare import compare

from mpc.crane import scenarios

if __name__ == "__main__":
    compare(scenarios.resonant_hold())
