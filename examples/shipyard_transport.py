"""Move the load 20 m with the shipyard gantry in turbulent wind (12 m/s, Kaimal 15 %) and in
a discrete gust; compare all controllers."""

from _compare import compare

from mpc.crane import scenarios

if __name__ == "__main__":
    compare(scenarios.transport(turbulent=True))
    compare(scenarios.transport())
