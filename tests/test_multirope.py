"""Multi-rope hook blocks: description, loop closures, static rope tensions and drift.

Independent values: the block weight ``m g`` and its share per rope from statics (four symmetric
ropes carry ``m g / 4`` vertically each, ``m g ℓ / (4 h)`` along an inclined rope of length ``ℓ``
and drop ``h``), and the rope geometry from the spec's numbers.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from crane_pin.description import CraneSpec, shipped_spec, to_urdf  # noqa: E402
from crane_pin.dynamics.constrained import (  # noqa: E402
    ConstrainedCraneDynamics,
    assemble,
    dynamics_for,
)
from crane_pin.dynamics.forward import CraneDynamics  # noqa: E402
from crane_pin.exceptions import DescriptionError  # noqa: E402
from crane_pin.model import load, load_urdf_string  # noqa: E402
from crane_pin.simulation import simulate  # noqa: E402
from crane_pin.wind.turbulence import TurbulentWind  # noqa: E402

G = 9.81
M = 20000.0


def _spec(count: int, top: tuple[float, float], block: tuple[float, float],
          mass_per_length: float = 1e-3, **extra) -> CraneSpec:
    data = dict(name="block_test", height=50.0,
                gantry=dict(mass=4e5, lower=-100, upper=100, force_limit=1e5, speed_limit=1),
                trolley=dict(mass=6e4, lower=-25, upper=25, force_limit=1e5, speed_limit=1),
                rope=dict(length=25.0, mass_per_length=mass_per_length),
                hook=dict(mass=M, size=[3.0, 3.0, 2.0]),
                ropes=dict(count=count, top_spread=list(top), block_spread=list(block)))
    data.update(extra)
    return CraneSpec.from_dict(data, source="test.yaml")


def test_yaml_round_trip_keeps_the_ropes_section():
    spec = shipped_spec("shipyard_gantry_4rope")
    again = CraneSpec.from_dict(__import__("yaml").safe_load(spec.to_yaml()))
    assert again.ropes == spec.ropes
    assert again.ropes.count == 4 and again.ropes.top_spread == (2.0, 2.0)


@pytest.mark.parametrize("ropes, field", [
    (dict(count=3), "count"),
    (dict(count=4, block_spread=[4.0, 1.0]), "block_spread"),
    (dict(count=2, block_spread=[0.0, 0.0]), "block_spread"),
    (dict(count=2, top_spread=[-1.0, 0.0], block_spread=[1.0, 0.0]), "top_spread"),
    (dict(count=2, top_spread=[1.0], block_spread=[1.0, 0.0]), "top_spread"),
])
def test_bad_ropes_section_names_the_field(ropes, field):
    data = shipped_spec("shipyard_gantry").to_dict() | {"ropes": ropes}
    with pytest.raises(DescriptionError, match=field):
        CraneSpec.from_dict(data, source="bad.yaml")


def test_multi_rope_needs_single_links_and_no_hoist():
    data = shipped_spec("shipyard_gantry_chain").to_dict()
    data["ropes"] = dict(count=2, top_spread=[2.0, 0.0], block_spread=[2.0, 0.0])
    with pytest.raises(DescriptionError, match="n_links"):
        CraneSpec.from_dict(data, source="chain.yaml")


def test_loop_closures_are_read_and_closed_at_q0():
    spec = _spec(4, (6.0, 4.0), (2.0, 2.0))
    crane = load_urdf_string(to_urdf(spec))
    assert [c.name for c in crane.closures] == ["rope_1", "rope_2", "rope_3", "rope_4"]
    dyn = dynamics_for(crane)
    assert isinstance(dyn, ConstrainedCraneDynamics)
    assert dyn.constraint_gaps(crane.q0).max() < 1e-12
    # The centre of mass hangs rope.length below the sheaves, centred under the trolley.
    np.testing.assert_allclose(crane.hook_position(crane.q0), [0.0, 0.0, 25.0], atol=1e-12)
    np.testing.assert_allclose(crane.sway_angles(crane.q0), [0.0, 0.0], atol=1e-12)
    # Rope 1 runs from sheave (3, 2, 50) to the block corner (1, 1, 26).
    np.testing.assert_allclose(dyn.rope_directions(crane.q0)[0],
                               np.array([2.0, 1.0, 24.0]) / math.sqrt(581.0), atol=1e-12)
    assert isinstance(dynamics_for(load("shipyard_gantry")), CraneDynamics)


def test_bad_loop_closure_names_the_link():
    urdf = to_urdf(_spec(2, (2.0, 0.0), (2.0, 0.0))).replace('child_link="hook"',
                                                            'child_link="block"', 1)
    with pytest.raises(DescriptionError, match="block"):
        load_urdf_string(urdf, "bad.urdf")


@pytest.mark.parametrize("count, top, block", [
    (4, (2.0, 2.0), (2.0, 2.0)), (2, (2.0, 0.0), (2.0, 0.0)),
    (4, (8.0, 6.0), (2.0, 3.0)), (2, (6.0, 0.0), (2.0, 0.0))])
def test_static_tensions_carry_the_block_weight(count, top, block):
    crane = load_urdf_string(to_urdf(_spec(count, top, block)))
    dyn = dynamics_for(crane)
    q, v, u = crane.q0, np.zeros(crane.nv), np.zeros(2)
    assert np.abs(dyn.acceleration(q, v, u)).max() < 1e-9
    forces = dyn.rope_forces(q, v, u)
    tensions = dyn.tensions(q, v, u)
    weight = M * G
    assert forces[:, 2].sum() == pytest.approx(weight, rel=1e-6)
    assert np.abs(forces[:, :2].sum(axis=0)).max() < 1e-6 * weight
    # Each rope: vertical share m g / n; along its chord m g ℓ / (n h).
    h = 25.0 - 1.0
    dx, dy = (top[0] - block[0]) / 2, (top[1] - block[1]) / 2
    ell = math.sqrt(h * h + dx * dx + dy * dy)
    np.testing.assert_allclose(tensions, weight * ell / (count * h), rtol=1e-6)
    if top == block:
        assert tensions.sum() == pytest.approx(weight, rel=1e-6)


def test_tensions_stay_positive_and_drift_bounded_in_gusty_wind(tmp_path):
    crane = load("shipyard_gantry_4rope")
    dyn = dynamics_for(crane)
    wind = TurbulentWind(20.0, 0.2, seed=3, duration=600.0, direction_deg=60.0, z=25.0)
    traj = simulate(crane, wind=wind, duration=120.0, dynamics=dyn)
    gaps = np.array([dyn.constraint_gaps(q) for q in traj.q])
    idx = np.arange(0, len(traj), 10)
    tensions = np.array([dyn.tensions(traj.q[k], traj.v[k], traj.u[k], wind, traj.t[k])
                         for k in idx])
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    ax1.semilogy(traj.t, np.maximum(gaps, 1e-16))
    ax1.set_ylabel("closure gap |φ| [m]")
    ax2.plot(traj.t[idx], tensions / 1e3)
    ax2.set_ylabel("rope tension [kN]")
    ax2.set_xlabel("t [s]")
    # kept for a person to look at in $CRANE_PIN_TEST_OUTPUT; never written into the repository
    out = Path(os.environ.get("CRANE_PIN_TEST_OUTPUT") or tmp_path)
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "multirope_drift.png")
    plt.close(fig)
    assert (out / "multirope_drift.png").stat().st_size > 0
    assert gaps.max() < 1e-3, "Baumgarte stabilisation must keep the rope length to < 1 mm"
    assert gaps[len(gaps) // 2:].max() < 2 * gaps[: len(gaps) // 2].max() + 1e-5  # not growing
    assert tensions.min() > 0.2 * M * G / 4, "a rope went (nearly) slack"
    assert tensions.max() < 3.0 * M * G / 4


def test_assemble_closes_a_displaced_start():
    crane = load("shipyard_gantry_2rope")
    dyn = dynamics_for(crane)
    q = crane.q0.copy()
    q[crane.q_index("block_x")] = 0.8
    closed = assemble(dyn, q, fixed=("block_x",))
    assert closed[crane.q_index("block_x")] == 0.8
    assert dyn.constraint_gaps(closed).max() < 1e-10
    # Parallel ropes: the block translates on a circle of the rope length, without yawing.
    assert crane.hook_twist(closed) == pytest.approx(0.0, abs=1e-9)
    z = crane.hook_position(closed)[2]
    assert z == pytest.approx(25.0 + 24.0 - math.sqrt(24.0 ** 2 - 0.8 ** 2), abs=1e-9)
