"""Sway and twist frequencies of multi-rope blocks against the closed forms of docs/physics.md §5.

Free oscillations are simulated on cranes with very heavy carriages (1e9 kg, so the trolley
stands still: the cart correction ``ω² = g/L (1 + m/M)`` is 2e-5) and ropes of negligible mass.
Frequencies are counted from zero crossings and compared with
:mod:`crane_pin.reference.multirope` (derived from the geometry alone) and with ``√(g/L)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from forked import case_key, fork_tests, outcome

from crane_pin.description import CraneSpec, to_urdf
from crane_pin.dynamics.constrained import assemble, dynamics_for
from crane_pin.model import load_urdf_string
from crane_pin.reference.multirope import sway_frequency, twist_frequency
from crane_pin.simulation import simulate

G = 9.81
M = 20000.0
H = 24.0                      # sheave-to-attachment drop: 25 m to the CoM minus half the block
IY = M * (9.0 + 4.0) / 12     # 3 × 3 × 2 m box
IZ = M * (9.0 + 9.0) / 12


def _crane(count: int, top: tuple[float, float], block: tuple[float, float],
           rope: float = 25.0):
    heavy = dict(mass=1e9, lower=-100, upper=100, force_limit=1e5, speed_limit=1)
    ropes = None if count == 1 else dict(count=count, top_spread=list(top),
                                         block_spread=list(block))
    spec = CraneSpec.from_dict(dict(
        name="modes", height=50.0, gantry=heavy, trolley=heavy | {"lower": -25, "upper": 25},
        rope=dict(length=rope, mass_per_length=1e-3),
        hook=dict(mass=M, size=[3.0, 3.0, 2.0], point_mass=count == 1), ropes=ropes))
    return load_urdf_string(to_urdf(spec))


def _frequency(x: np.ndarray, t: np.ndarray) -> float:
    """Angular frequency from the zero crossings of ``x − mean`` [rad/s]."""
    x = x - x.mean()
    i = np.flatnonzero(np.sign(x[:-1]) * np.sign(x[1:]) < 0)
    crossings = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    return math.pi * (len(crossings) - 1) / (crossings[-1] - crossings[0])


def _free(crane, joint: str, value: float, duration: float, output) -> float:
    dyn = dynamics_for(crane)
    q = crane.q0.copy()
    q[crane.q_index(joint)] = value
    if crane.closures:
        q = assemble(dyn, q, fixed=(joint,))
    traj = simulate(crane, duration=duration, dt=0.02, q0=q, dynamics=dyn)
    return _frequency(np.array([output(crane, qq) for qq in traj.q]), traj.t)


def _hook_x(crane, q):
    return crane.hook_position(q)[0]


def _twist(crane, q):
    return crane.hook_twist(q)


def _four_parallel_ropes_sway_like_one_rope_of_that_length() -> None:
    four = _free(_crane(4, (2.0, 2.0), (2.0, 2.0)), "block_x", 0.2, 50.0, _hook_x)
    # One rope of the same length (24 m, point-mass hook at its end).
    one = _free(_crane(1, (0, 0), (0, 0), rope=H), "rope_1_sway_x", 0.2 / H, 50.0, _hook_x)
    assert four == pytest.approx(math.sqrt(G / H), rel=3e-3)
    assert four == pytest.approx(one, rel=3e-3)


def _parallel_ropes_at_the_corners_twist_at_root_three_times_sway() -> None:
    twist = _free(_crane(4, (3.0, 3.0), (3.0, 3.0)), "block_yaw", 0.05, 30.0, _twist)
    assert twist == pytest.approx(math.sqrt(3 * G / H), rel=3e-3)


def _inclined_reeving_raises_sway_and_twist_as_predicted(count: int, spread: float) -> None:
    k = 3.0
    top = (k * spread, k * spread if count == 4 else 0.0)
    block = (spread, spread if count == 4 else 0.0)
    inclined = _crane(count, top, block)
    sway = _free(inclined, "block_x", 0.2, 50.0, _hook_x)
    expected = sway_frequency(H, k, spread / 2, 1.0, M, IY)
    assert expected > 1.15 * math.sqrt(G / H)   # the prediction is a real rise...
    assert sway == pytest.approx(expected, rel=5e-3)   # ...and the simulator follows it
    twist = _free(inclined, "block_yaw", 0.05, 30.0, _twist)
    rb2 = (spread / 2) ** 2 * (2 if count == 4 else 1)
    parallel = _free(_crane(count, block, block), "block_yaw", 0.05, 30.0, _twist)
    assert parallel == pytest.approx(twist_frequency(H, 1.0, rb2, M, IZ), rel=5e-3)
    assert twist == pytest.approx(twist_frequency(H, k, rb2, M, IZ), rel=5e-3)
    assert twist / parallel == pytest.approx(math.sqrt(k), rel=5e-3)  # stiffness × k


#: The free-oscillation tests' bodies, longest first, by test name.
_RUNS = {"test_inclined_reeving_raises_sway_and_twist_as_predicted":
         _inclined_reeving_raises_sway_and_twist_as_predicted,
         "test_four_parallel_ropes_sway_like_one_rope_of_that_length":
         _four_parallel_ropes_sway_like_one_rope_of_that_length,
         "test_parallel_ropes_at_the_corners_twist_at_root_three_times_sway":
         _parallel_ropes_at_the_corners_twist_at_root_three_times_sway}


@pytest.fixture(scope="module")
def runs(request: pytest.FixtureRequest) -> dict:
    """The selected tests of :data:`_RUNS`, two at a time in forked children
    (:func:`forked.fork_tests`; 16 s one by one at load ~4)."""
    return fork_tests(request, _RUNS)


def test_four_parallel_ropes_sway_like_one_rope_of_that_length(runs, request):
    outcome(runs[case_key(request.node)])


def test_parallel_ropes_at_the_corners_twist_at_root_three_times_sway(runs, request):
    outcome(runs[case_key(request.node)])


@pytest.mark.parametrize("count, spread", [(4, 2.0), (2, 2.0)])
def test_inclined_reeving_raises_sway_and_twist_as_predicted(count, spread, runs, request):
    outcome(runs[case_key(request.node)])


def test_closed_form_reproduces_the_planar_table_of_physics_md():
    # docs/physics.md §5: L = 20 m ropes, b = 1 m, point-mass block on the attachment line.
    for a, ratio in ((1.0, 1.000), (2.0, 1.003), (3.0, 1.018), (5.0, 1.111)):
        h = math.sqrt(20.0 ** 2 - (a - 1.0) ** 2)
        w = sway_frequency(h, a, 1.0, 0.0, 1.0, 0.0)
        assert w / math.sqrt(G / 20.0) == pytest.approx(ratio, abs=1e-3)
