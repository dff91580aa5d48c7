"""Identification you can trust: the run's wind is replayed at every drag body, and a parameter
the record does not excite is said to be so.

One simulated record of ``shipyard_gantry`` (multisine forces on both axes, coherent Kaimal
turbulence, whose wind differs between the hook and the rope link 12 m above it), measured with
sensor noise (1 mm, 1 mrad, 5 mm/s, 2 mrad/s).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import crane_pin.cli.identify  # noqa: F401  (registers the command)
from crane_pin.cli.app import app
from crane_pin.identify import identify_friction
from crane_pin.model import load
from crane_pin.simulation import simulate

TRUTH = {"gantry_viscous": 5000.0, "gantry_coulomb": 5000.0, "trolley_viscous": 1000.0,
         "trolley_coulomb": 1000.0, "pivot_damping": 50000.0}
WIND = "kaimal:10:ti=0.15:seed=4@60"
NOISE_Q, NOISE_V = [1e-3, 1e-3, 1e-3, 1e-3], [5e-3, 5e-3, 2e-3, 2e-3]


def _excitation(t, q, v, w):
    return np.array([40e3 * np.sin(2 * np.pi * t / 25) + 15e3 * np.sin(2 * np.pi * t / 9 + 1),
                     12e3 * np.sin(2 * np.pi * t / 17 + 0.5) + 5e3 * np.sin(2 * np.pi * t / 6.3)])


@pytest.fixture(scope="module")
def crane():
    return load("shipyard_gantry")


@pytest.fixture(scope="module")
def clean(crane):
    return simulate(crane, controller=_excitation, wind=WIND, duration=30.0, control_dt=0.1,
                    sample_dt=0.1)


def _noisy(traj, seed):
    rng = np.random.default_rng(seed)
    out = type(traj)(**{**traj.__dict__})
    out.q = traj.q + rng.normal(size=traj.q.shape) * NOISE_Q
    out.v = traj.v + rng.normal(size=traj.v.shape) * NOISE_V
    out.info = {}
    return out


def test_hook_wind_for_every_body_is_biased(crane, clean):
    replayed = identify_friction(crane, _noisy(clean, 0), wind=WIND)
    hook_only = identify_friction(crane, _noisy(clean, 0))
    err = {n: abs(v / TRUTH[n] - 1) for n, v in zip(replayed.names, replayed.values)}
    err_hook = {n: abs(v / TRUTH[n] - 1) for n, v in zip(hook_only.names, hook_only.values)}
    assert max(err.values()) < 0.05
    assert max(err_hook.values()) > 2 * max(err.values())


def test_a_parameter_the_record_does_not_excite_is_said_so(crane, tmp_path):
    # the gantry never moves: nothing tells its friction
    def trolley_only(t, q, v, w):
        return np.array([0.0, _excitation(t, q, v, w)[1]])

    still = simulate(crane, controller=trolley_only, duration=30.0, control_dt=0.1,
                     sample_dt=0.1, q0={"rope_1_sway_y": 0.05})
    path = still.to_csv(tmp_path / "still.csv")
    out = tmp_path / "fit.json"
    res = CliRunner().invoke(app, ["identify", "shipyard_gantry", str(path), "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "gantry_viscous   not excited by this record: held at the URDF's 5000" in res.output
    fit = json.loads(out.read_text())
    for name in ("gantry_viscous", "gantry_coulomb"):
        assert fit[name]["excited"] is False and fit[name]["value"] is None
    assert fit["trolley_viscous"]["excited"] is True
    assert fit["trolley_viscous"]["value"] == pytest.approx(1000.0, rel=0.01)


#: Noise seeds of the coverage study.
COVERAGE_SEEDS = range(20)
#: Least number of the 20 intervals of each parameter that must hold the truth: the binomial
#: lower 99 % bound for 95 % intervals (P(X ≤ 15 | n = 20, p = 0.95) = 0.3 %).
COVERAGE_MIN = 16


@pytest.mark.slow   # 14-20 s CPU (the compiled rollout; 73 s before it), twice that in wall time
def test_intervals_cover_the_truth_under_measurement_noise(crane):
    # One accurate record (rtol 1e-10: its own error, 5e-5 m, is far below the 1 mm noise;
    # at simulate's default tolerances a 60 s record of this run is 0.9 mm off and its
    # bias, not the estimator, decides the coverage), 20 noise seeds. The rope starts at 0.08
    # rad so that 15 s excite the pivot damping too. Measured (seeds 0–19): 92/100 intervals
    # hold the truth, per parameter 17, 17, 20, 20, 18 of 20; on a 20 s record
    # 93/100, and 87/100 (the trolley 16 of 20) with the wind replayed at the measured
    # positions only.
    record = simulate(crane, controller=_excitation, wind=WIND, duration=15.0, control_dt=0.1,
                      sample_dt=0.1, rtol=1e-10, atol=1e-11, q0={"rope_1_sway_x": 0.08})
    hits = dict.fromkeys(TRUTH, 0)
    for seed in COVERAGE_SEEDS:
        fit = identify_friction(crane, _noisy(record, seed), wind=WIND)
        assert fit.not_excited == {}, seed                   # every parameter is reported
        for name, sd, low, high in zip(fit.names, fit.stderr, fit.low, fit.high):
            hits[name] += bool(low <= TRUTH[name] <= high)
            # informative, not just wide (measured: at most 4.4 % on the axes, 16 % on the pivot)
            assert sd < (0.3 if name == "pivot_damping" else 0.1) * TRUTH[name], (seed, name)
    assert all(k >= COVERAGE_MIN for k in hits.values()), hits
