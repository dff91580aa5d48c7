"""The multi-rope reduced model's drag equilibrium is the plant's.

The plant's is solved on the constrained Pinocchio model (:func:`equilibrium`: the block, the
ropes and the loop closures, the carriages held by their drives); the reduced model's by
setting its own ``ẋ = f(x, u, w)`` to zero over the sway angles, the twist and the drive forces.
The two are computed independently, at wind speeds other than the one the model takes its drag
areas from (:data:`mpc.crane.model.COMPLIANCE_WIND`).
"""

from __future__ import annotations

import dataclasses
import importlib
import logging
import re
import warnings

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import root

from crane_pin import laws
from crane_pin.analysis.equilibrium import equilibrium, equilibrium_start
from crane_pin.description import to_urdf
from crane_pin.description.shipped import shipped_spec
from crane_pin.dynamics.constrained import (
    ASSEMBLY_TOLERANCE,
    SINGULAR_GAP_TOLERANCE,
    ConstrainedCraneDynamics,
    assemble_state,
)
from crane_pin.exceptions import (
    AnalysisError,
    AssemblyError,
    ControllerError,
    DriveLimitWarning,
)
from crane_pin.model import load, load_urdf_string
from crane_pin.simulation import simulate
from crane_pin.simulation.controller import ConstantForce
from crane_pin.simulation.simulate import assembled_start
from crane_pin.wind.constant import ConstantWind
from mpc.crane import model as crane_model
from mpc.crane.controller import CraneMPC
from mpc.crane.model import PendulumParameters, ReducedModelWarning, pendulum_model

BLOCKS = ("shipyard_gantry_2rope", "shipyard_gantry_4rope")
#: The module (the package's name ``equilibrium`` is the function)
equilibrium_module = importlib.import_module("crane_pin.analysis.equilibrium")


def _model_equilibrium(pm, wind: np.ndarray) -> tuple[np.ndarray, np.ndarray, float,
                                                      np.ndarray]:
    """Rest state of the reduced model in a steady wind with the carriages at 0: ``(hook [m],
    sway angles [rad], twist [rad], drive forces [N])``."""
    ns = pm.nx // 2

    def state(z: np.ndarray) -> np.ndarray:
        x = np.zeros(pm.nx)
        x[2:ns] = z[:ns - 2]
        return x

    def residual(z: np.ndarray) -> np.ndarray:
        return pm.f(state(z), z[ns - 2:], wind).full().ravel()[ns:]

    sol = root(residual, np.zeros(ns), method="hybr", tol=1e-14)
    assert np.max(np.abs(residual(sol.x))) < 1e-10, sol.message
    x = state(sol.x)
    return (pm.hook(x).full().ravel(), pm.sway(x).full().ravel()[:2], float(x[ns - 1]),
            sol.x[ns - 2:] * pm.u_scale)


@pytest.mark.parametrize("name", BLOCKS)
def test_reduced_model_drag_equilibrium_is_the_plants(name):
    """Hook offset within 1.5 mm of the plant's (0.2-1.2 m) in 7 and 16 m/s along x and y, the
    sway there on the MPC's reference ``atan(k |w| w)`` of the model's drag gain, the drives
    holding it with the plant's force, and the block's twist in the cross wind within 1 % of the
    plant's (0.05-0.5 rad; the block's own inertia with the sway's frequency put it 1-3 % off)."""
    crane = load(name)
    pm = pendulum_model(crane)
    rest = crane.hook_position(crane.q0)
    for speed in (7.0, 16.0):
        for axis in (0, 1):
            wind = np.zeros(2)
            wind[axis] = speed
            plant = equilibrium(crane, wind)
            hook, sway, twist, u = _model_equilibrium(pm, wind)
            offset = plant.hook[:2] - rest[:2]
            assert offset[axis] > 0.2
            # the plant's eccentric block twists in a cross wind and shifts the hook by
            # 0.6 mm across it at 16 m/s (the model's twist does not move its hook)
            np.testing.assert_allclose(hook[:2] - rest[:2], offset, atol=1.5e-3,
                                       err_msg=f"{name} wind {wind}")
            # k is the small-sway gain: the pivot's drop d below the trolley leaves a relative
            # d / (2 ℓ) tan² θ (6e-5 at 16 m/s, 3 µrad)
            np.testing.assert_allclose(sway, np.arctan(pm.drag_gain * speed * wind), atol=1e-5)
            # the drives hold the whole drag, the ropes' as well as the block's (1 N: the
            # idle axis, 0 in both up to round-off)
            np.testing.assert_allclose(u, plant.u, rtol=1e-3, atol=1.0,
                                       err_msg=f"{name} wind {wind}")
            assert twist == pytest.approx(crane.hook_twist(plant.q), rel=1e-2, abs=1e-6)


def test_parallel_ropes_drag_equilibrium_in_closed_form():
    """Four parallel ropes of drop ℓ make a parallelogram: the block translates on a circle of
    radius ℓ and each rope's drag point (its middle) moves half as far, so virtual work gives
    ``tan θ = (F_b + F_r / 2) / ((m_b + m_r / 2) g)`` and the hook offset ``ℓ sin θ``. The old
    lumping (a moment-equivalent area about the reduced pendulum's pivot) put the 4-rope block
    12 mm short of it in 12 m/s."""
    name = "shipyard_gantry_4rope"
    spec = shipped_spec(name)
    crane = load(name)
    drop = spec.rope.length - spec.hook.size[2] / 2  # ropes attach to the block's top face
    count = spec.ropes.count
    rope_cda = count * spec.rope.drag_coefficient * spec.rope.diameter * drop
    rope_mass = count * spec.rope.mass_per_length * drop
    wind = np.array([12.0, 0.0])
    pressure = float(laws.drag_force(1.0, wind[:1], laws.AIR_DENSITY, laws.NUMPY)[0])
    theta = np.arctan(pressure * (spec.hook.cda + rope_cda / 2)
                      / ((spec.hook.mass + rope_mass / 2) * crane.gravity))
    expected = drop * np.sin(theta)
    rest = crane.hook_position(crane.q0)
    plant = equilibrium(crane, wind).hook - rest
    assert plant[0] == pytest.approx(expected, abs=1e-5)
    hook, _, _, _ = _model_equilibrium(pendulum_model(crane), wind)
    assert hook[0] - rest[0] == pytest.approx(expected, abs=2e-5)
    par = PendulumParameters.from_crane(crane)
    # the carriages carry the rest of the hung drag (half the ropes')
    np.testing.assert_allclose(par.cda_carriage + par.cda_eq[:2], spec.hook.cda + rope_cda)


def _variant(base: str, source: str, **ropes) -> object:
    """A shipped block with other rope geometry (:class:`crane_pin.description.reeving.Reeving`
    fields), loaded from its URDF text under the file name ``source``."""
    spec = shipped_spec(base)
    spec = dataclasses.replace(spec, name=source.removesuffix(".urdf"),
                               ropes=dataclasses.replace(spec.ropes, **ropes))
    return load_urdf_string(to_urdf(spec), source)


@pytest.mark.parametrize("name", BLOCKS)
def test_shipped_blocks_have_no_caveat(name):
    """The shipped blocks' rope planes are x and y and their loops close: no warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReducedModelWarning)
        assert PendulumParameters.from_crane(load(name)).caveats == ()


def test_diagonal_rope_plane_warns_of_the_cross_wind_offset():
    """Two ropes in the diagonal plane: the wind along x also pushes the hook along y (by 2 %
    of its offset: the plant's 11 mm of 0.56 m at 11 m/s), which the reduced model's x and y
    sway planes leave out. The caveat names the crane's file and states that ratio."""
    crane = _variant("shipyard_gantry_2rope", "diagonal_2rope.urdf", top_spread=(2.0, 2.0),
                     block_spread=(2.0, 2.0))
    with pytest.warns(ReducedModelWarning, match=r"diagonal_2rope\.urdf.*across the wind"):
        par = PendulumParameters.from_crane(crane)
    assert len(par.caveats) == 1
    stated = float(par.caveats[0].split("across the wind by ")[1].split("%")[0]) / 100
    plant = equilibrium(crane, (11.0, 0.0)).hook - crane.hook_position(crane.q0)
    assert abs(plant[1] / plant[0]) == pytest.approx(stated, rel=0.05)


def test_inclined_two_rope_block_warns_of_negative_carriage_drag():
    """An inclined 2-rope block is stiffer along its rope plane (C_x 0.0054 vs C_y 0.0079
    m/(N/m²)): one l_eq for both planes gives the y carriage a negative drag area."""
    crane = _variant("shipyard_gantry_2rope", "inclined_2rope.urdf", top_spread=(6.0, 0.0),
                     block_spread=(2.0, 0.0))
    with pytest.warns(ReducedModelWarning, match=r"negative carriage drag area \(y -"):
        par = PendulumParameters.from_crane(crane)
    assert par.cda_carriage[1] < 0 < par.cda_carriage[0]
    assert par.caveats and all("across the wind" not in c for c in par.caveats)


def test_failed_compliance_equilibrium_says_it_was_building_the_reduced_model(monkeypatch):
    """An equilibrium that fails inside the MPC's construction names the reduced model, the
    crane's file, the wind and the solver's reason."""
    crane = load_urdf_string(to_urdf(shipped_spec("shipyard_gantry_4rope")), "four_rope.urdf")

    def fail(*args, **kwargs):
        raise AnalysisError("did not converge: largest acceleration 0.1 > tol 1e-10")

    monkeypatch.setattr(equilibrium_module, "equilibrium", fail)
    with pytest.raises(ControllerError, match=r"building the reduced model of crane "
                       r"'shipyard_gantry_4rope' \(four_rope\.urdf\): the static equilibrium "
                       r"at 1 m/s along x failed: did not converge"):
        CraneMPC(crane, (5.0, 0.0), model="pendulum")


def test_open_loops_in_the_compliance_equilibrium_are_a_caveat(monkeypatch):
    """A 1 m/s equilibrium whose rope loops stay 1e-6 m open (the constrained model's gaps
    stubbed: the shipped blocks close to 1e-15 m) gives the drag areas a caveat."""
    crane = load_urdf_string(to_urdf(shipped_spec("shipyard_gantry_4rope")), "four_rope.urdf")
    monkeypatch.setattr(crane_model.ConstrainedCraneDynamics, "constraint_gaps",
                        lambda self, q: np.full(len(crane.closures), 1e-6))
    with pytest.warns(ReducedModelWarning, match=r"four_rope\.urdf.*loops 1e-06 m open"):
        par = PendulumParameters.from_crane(crane)
    assert len(par.caveats) == 1
    # the controller says so on its console line and in its summary
    with pytest.warns(ReducedModelWarning):
        ctrl = CraneMPC(crane, (5.0, 0.0), model="pendulum")
    assert ctrl.describe().endswith(f"; caveat: {par.caveats[0]}")
    assert ctrl.summary()["caveats"] == list(par.caveats)


@pytest.mark.parametrize("name, speed, direction", [("shipyard_gantry_2rope", 12.0, 45.0),
                                                    ("shipyard_gantry_2rope", 20.0, -60.0),
                                                    ("shipyard_gantry_4rope", 20.0, 0.0),
                                                    ("shipyard_gantry_4rope", 5.0, 30.0)])
def test_an_equilibrium_is_a_start_the_simulator_takes(name, speed, direction):
    """The loops of a returned equilibrium pass the simulator's start check (the same
    :data:`ASSEMBLY_TOLERANCE`): closed to round-off where the closure Jacobian is regular,
    and the 4-rope block at 5 m/s and 30° just under it (7e-11 m)."""
    crane = load(name)
    eq = equilibrium(crane, ConstantWind(speed, direction))
    assert np.max(ConstrainedCraneDynamics(crane).constraint_gaps(eq.q)) < ASSEMBLY_TOLERANCE
    q, _, start = assembled_start(crane, eq.q, None)
    np.testing.assert_array_equal(q, eq.q)
    assert start.iterations == 0


@pytest.mark.parametrize("speed, direction", [(12.0, 45.0), (12.0, 90.0), (25.0, 45.0)])
def test_four_parallel_ropes_in_oblique_wind_start_at_rest_in_their_equilibrium(
        speed, direction, caplog):
    """Four parallel ropes of a square block swung along a diagonal cannot twist with their
    loops closed, so the ``v̇ = 0`` state in an oblique wind (twisted 0.1 rad at 12 m/s 45°)
    leaves them open, 1.6e-7 m at 12 m/s 45° and 1.7e-5 m at 25 m/s 45° (4.4e-9 m at 12 m/s
    along y), all of it along the closure Jacobian's near-singular direction (at 25 m/s the
    Euclidean split shows 1.6e-10 m of it along the regular directions, within its leak of
    5e-9 m). The plant holds that state: the start check takes it as given (it used
    to refuse the oblique ones and move the block 3.8 mm off rest in the wind along y), says so
    in the log, and a 5 s run from it at rest with the equilibrium's drive forces stays put."""
    crane = load_urdf_string(to_urdf(shipped_spec("shipyard_gantry_4rope")), "four_rope.urdf")
    wind = ConstantWind(speed, direction)
    eq = equilibrium(crane, wind)
    dyn = ConstrainedCraneDynamics(crane)
    gap = np.max(dyn.constraint_gaps(eq.q))
    assert ASSEMBLY_TOLERANCE < gap < SINGULAR_GAP_TOLERANCE  # open, where the plant holds it
    assert np.max(np.abs(dyn.acceleration(eq.q, eq.v, eq.u, wind.velocity(0.0)))) < 1e-12
    with caplog.at_level(logging.INFO, logger="crane_pin.dynamics.constrained"):
        q, v, start = assembled_start(crane, eq.q, np.zeros(crane.nv))
    np.testing.assert_array_equal(q, eq.q)
    assert start.iterations == 0 and start.kept_gap > ASSEMBLY_TOLERANCE
    assert start.summary().startswith("took the start as given: its rope loops are ")
    assert re.search(r"'shipyard_gantry_4rope' \(four_rope\.urdf\) are \S+ m open, .* along 1 "
                     r"near-singular direction.*taken as given, not moved", caplog.text)
    traj = simulate(crane, ConstantForce(eq.u), wind, duration=5.0, q0=eq.q, v0=v, dynamics=dyn)
    drift = max(np.max(np.abs(pin.difference(crane.model, eq.q, qt))) for qt in traj.q)
    # 2.4e-13 m or rad at 12 m/s 45°; the 12 m/s 90° start the check moved 3.8 mm drifted as far
    assert drift < 1e-9
    assert np.max(np.abs(traj.v)) < 1e-9


def test_a_start_open_along_a_regular_direction_is_refused():
    """The 12 m/s 45° equilibrium with its block raised 1 mm and all six block coordinates
    given: the ropes cannot reach, the gap lies along the closure Jacobian's regular
    directions, so the start check refuses it, naming the crane's file and the split."""
    crane = load_urdf_string(to_urdf(shipped_spec("shipyard_gantry_4rope")), "four_rope.urdf")
    eq = equilibrium(crane, ConstantWind(12.0, 45.0))
    block = ("block_x", "block_y", "block_z", "block_yaw", "block_pitch", "block_roll")
    start = eq.q.copy()
    start[crane.q_index("block_z")] += 1e-3
    with pytest.raises(AssemblyError, match=r"the rope loops of crane 'shipyard_gantry_4rope' "
                       r"\(four_rope\.urdf\) do not close with the given coordinates "
                       r"\(block_x, .*, block_roll\) held: smallest gap 0\.000999 m .*"
                       r"nearest configuration closed but along the closure Jacobian's "
                       r"near-singular directions has .*block_z 0\.01088 -> 0\.009855.*"
                       r"of the start's own gap, "
                       r"0\.001 m lies along the regular directions of the closure Jacobian and "
                       r"1\.[56]\de-07 m along its near-singular ones"):
        assemble_state(crane, start, given_q=block)


@pytest.mark.parametrize("name, direction", [("shipyard_gantry_2rope", 0.0),
                                             ("shipyard_gantry_4rope", 45.0)])
def test_a_multi_rope_block_starts_in_its_drag_equilibrium(name, direction):
    # --start equilibrium and the closed-loop scenarios: the block's joints at the plant's
    # equilibrium (it used to start hanging at rest and swing): under the holding forces the
    # run stays where it starts
    crane = load(name)
    wind = ConstantWind(12.0, direction)
    start = equilibrium_start(crane, wind)
    driven = set(crane.roles.joints.values())
    assert set(start) == {crane.model.names[j] for j in range(1, crane.model.njoints)
                          if j not in driven}
    u = equilibrium(crane, wind=wind.velocity(0.0, float(crane.hook_position(crane.q0)[2]))[:2]).u
    tr = simulate(crane, ConstantForce(u), wind, duration=2.0, q0=start)
    q = np.asarray(tr.q)
    hook = crane.model.names[crane.hook_joint]
    assert q[0, crane.q_index(crane.hook_joint)] == start[hook]  # taken as given
    assert np.abs(q - q[0]).max() < 1e-9
    hanging = simulate(crane, ConstantForce(u), wind, duration=2.0)
    assert np.abs(np.asarray(hanging.q) - np.asarray(hanging.q)[0]).max() > 1e-3  # it swings


def test_an_equilibrium_beyond_a_drive_limit_is_said():
    # 25 m/s across the bridge needs 26.8 kN on the 25 kN trolley drive: the state is the
    # plant's equilibrium, which the motors cannot hold (a closed loop there saturates)
    crane = load("shipyard_gantry_4rope")
    with pytest.warns(DriveLimitWarning, match=r"2\.682e\+04 N on the trolley axis.*2\.5e\+04 N"):
        eq = equilibrium(crane, wind=(0.0, 25.0))
    assert abs(eq.u[1]) > crane.force_limits[1]
    with warnings.catch_warnings():
        warnings.simplefilter("error", DriveLimitWarning)
        equilibrium(crane, wind=(0.0, 12.0))
