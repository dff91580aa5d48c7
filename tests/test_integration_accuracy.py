"""Accuracy of the default integration on starts that excite every mode, and its two engines.

The issue's bar: at the default tolerances the hook stays within 0.1 mm and every joint within
0.1 mrad of a converged run over 20 s, on any crane and any start. A start with one small angle
excites only the first mode (the easy case); here every rope joint gets its own random angle, so
the fastest modes of a chain swing too, and the INTECO lab crane adds its stiff smoothed Coulomb
friction. The converged reference is the same crane at rtol = 1e-11.
"""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest
from cad_crane import ROLES, write_cad_crane
from forked import case_key, fork_tests, outcome

from crane_pin.description import shipped_spec, to_urdf
from crane_pin.exceptions import SimulationError
from crane_pin.model import load, load_urdf_string
from crane_pin.simulation import simulate
from crane_pin.wind.base import WindField

HOOK_BAR = 1e-4    # [m]
JOINT_BAR = 1e-4   # [rad]
TIGHT = {"rtol": 1e-11, "atol": 1e-12}

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="the twin is compiled by gcc")


def _gantry_with_links(n: int):
    base = shipped_spec("shipyard_gantry")
    spec = dataclasses.replace(base, name=f"gantry_{n}_links",
                               rope=dataclasses.replace(base.rope, n_links=n))
    return load_urdf_string(to_urdf(spec), spec.name)


def _multimode_start(crane, seed: int, amplitude: float) -> dict[str, float]:
    """A random angle on every rope joint (both planes): all modes of the rope swing."""
    rng = np.random.default_rng(seed)
    names = [crane.joint_names[crane.q_index(j)] for j in crane.roles.rope_joints]
    return {name: float(rng.uniform(-amplitude, amplitude)) for name in names}


def _errors(crane, q0, wind=None, duration=20.0, **kw) -> tuple[float, float, dict]:
    """Largest hook deviation [m] and largest joint deviation ([rad] or [m]: the bar is 1e-4 in
    both) of the default run from the tight one."""
    run = simulate(crane, wind=wind, duration=duration, q0=q0, sample_dt=0.02, **kw)
    ref = simulate(crane, wind=wind, duration=duration, q0=q0, sample_dt=0.02,
                   **(kw | TIGHT))
    hook = float(np.max(np.linalg.norm(run.hook - ref.hook, axis=1)))
    joints = float(np.max(np.abs(run.q - ref.q)))
    return hook, joints, run.info


def _three_link_rope_with_three_different_link_angles(seed: int) -> None:
    """Measured: hook 3.5e-4 / 3.2e-5 mm, joints 3.5e-4 / 3.6e-5 mrad at the defaults."""
    crane = _gantry_with_links(3)
    q0 = _multimode_start(crane, seed, 0.1)
    assert len({round(v, 6) for v in q0.values()}) == 6  # every link its own angle
    hook, joints, info = _errors(crane, q0, wind="const:10@30")
    assert info["engine"] == "compiled" and info["integrator"] == "dopri5"
    assert hook < HOOK_BAR and joints < JOINT_BAR, (hook, joints)


def _one_link_swung_wide_in_both_planes() -> None:
    """A ±0.5 rad swing in both planes with free carriages: the run is sensitive to its start
    (the deviation grows about tenfold every 5 s after t = 5 s), so this is the start that sets
    the default atol. Measured: hook 5.0e-3 mm, joints 4.3e-3 mrad at the defaults; atol 3e-8
    gives 0.33 mm, 1e-7 0.18 mm (over the bar)."""
    crane = load("shipyard_gantry")
    hook, joints, _ = _errors(crane, {"rope_1_sway_x": 0.5, "rope_1_sway_y": -0.5})
    assert hook < HOOK_BAR and joints < JOINT_BAR, (hook, joints)


def _shipped_eight_link_chain_started_in_all_modes() -> None:
    """Measured: hook 1.4e-6 mm, joints 1.4e-5 mrad at the defaults (the old default RK4 step
    was 5 mm and 34 mrad off on such a start)."""
    crane = load("shipyard_gantry_chain")
    hook, joints, _ = _errors(crane, _multimode_start(crane, 3, 0.05), wind="const:10@30")
    assert hook < HOOK_BAR and joints < JOINT_BAR, (hook, joints)


def _inteco_with_its_stiff_coulomb_friction() -> None:
    """The lab crane's smoothed Coulomb friction (v_s = 0.01) makes the cart dynamics stiff near
    rest: the step control follows it. Measured: hook 3e-7 mm, joints 4e-7 mrad."""
    crane = load("inteco_3d_crane")
    hook, joints, info = _errors(crane, _multimode_start(crane, 4, 0.3))
    assert info["rejected_steps"] < info["steps"]
    assert hook < HOOK_BAR and joints < JOINT_BAR, (hook, joints)


def _a_recorded_gusty_wind_keeps_the_bar_and_costs_no_rejected_steps() -> None:
    """The 10 Hz gust record (11 m/s, 5 % turbulence, a 9 m/s gust) is read as a C2 spline, so
    the integrator meets no kink at its samples: over 20 s of a free gantry it takes no rejected
    step and keeps the hook within the bar (over 30 s: 0.0025 mm; linear interpolation: 34
    rejected steps, 0.15 mm)."""
    from crane_pin.studies.forecast import gust_record

    crane = load("shipyard_gantry")
    hook, joints, info = _errors(crane, {"rope_1_sway_x": 0.05}, gust_record(), duration=20.0)
    assert hook < HOOK_BAR and joints < JOINT_BAR
    assert info["rejected_steps"] == 0


@needs_gcc
def test_tolerance_is_a_convergence_knob():
    """Tighter tolerances give a smaller error (the error is controlled, not fixed by a step)."""
    crane = _gantry_with_links(3)
    q0 = _multimode_start(crane, 5, 0.1)
    loose, _, loose_info = _errors(crane, q0, rtol=1e-5, atol=1e-6)
    default, _, default_info = _errors(crane, q0)
    assert default < loose / 10
    assert default_info["steps"] > loose_info["steps"]


@needs_gcc
@pytest.mark.parametrize("physics, amplitude", [("shipyard_gantry", 0.1),
                                                ("shipyard_gantry_chain", 0.05)])
def test_foreign_named_cad_crane_started_in_all_modes(tmp_path, physics, amplitude):
    """A user's crane: the CAD-exporter-style URDF (foreign names, STL meshes, role map) with the
    one-link and the 8-link physics, every rope joint at its own angle, found through the roles.
    Measured: hook 2.9e-4 / 2.7e-5 mm, joints 2.9e-4 / 5.8e-5 mrad at the defaults."""
    crane = load(write_cad_crane(tmp_path, physics), roles=ROLES, package_dirs=[tmp_path])
    q0 = _multimode_start(crane, 7, amplitude)
    assert len(q0) == 2 * shipped_spec(physics).rope.n_links
    assert not any(name.startswith("rope_") for name in q0)   # no shipped name left
    hook, joints, info = _errors(crane, q0, wind="const:10@30")
    assert info["engine"] == "compiled"
    assert hook < HOOK_BAR and joints < JOINT_BAR, (hook, joints)


def _four_rope_block_in_sway_and_twist_over_20_s() -> None:
    """The 4-rope block displaced in x and y (both sway modes) and set twisting (the twist mode;
    a finite yaw with a displaced block does not close the rigid parallel ropes, a yaw rate does),
    20 s in wind on the Pinocchio path. Measured: hook 2.3e-6 mm, joints 2.3e-6 mrad."""
    crane = load("shipyard_gantry_4rope")
    q0, v0 = {"block_x": 0.3, "block_y": -0.2}, {"block_x": 0.05, "block_yaw": -0.02}
    run = simulate(crane, wind="const:10@30", duration=20.0, q0=q0, v0=v0, sample_dt=0.02)
    ref = simulate(crane, wind="const:10@30", duration=20.0, q0=q0, v0=v0, sample_dt=0.02,
                   **TIGHT)
    yaw = crane.q_index("block_yaw")
    assert run.v[0, crane.v_index("block_yaw")] == pytest.approx(-0.02)  # kept by the assembly
    assert np.ptp(run.q[:, yaw]) > 0.01 and np.ptp(run.q[:, crane.q_index("block_y")]) > 0.3
    hook = float(np.max(np.linalg.norm(run.hook - ref.hook, axis=1)))
    joints = float(np.max(np.abs(run.q - ref.q)))
    assert hook < HOOK_BAR and joints < JOINT_BAR, (hook, joints)


#: The bodies of the module's longest runs, longest first, by test name (each test below
#: raises its own body's outcome).
_HEAVY = {"test_shipped_eight_link_chain_started_in_all_modes":
          _shipped_eight_link_chain_started_in_all_modes,
          "test_four_rope_block_in_sway_and_twist_over_20_s":
          _four_rope_block_in_sway_and_twist_over_20_s,
          "test_three_link_rope_with_three_different_link_angles":
          _three_link_rope_with_three_different_link_angles,
          "test_inteco_with_its_stiff_coulomb_friction": _inteco_with_its_stiff_coulomb_friction,
          "test_one_link_swung_wide_in_both_planes": _one_link_swung_wide_in_both_planes,
          "test_a_recorded_gusty_wind_keeps_the_bar_and_costs_no_rejected_steps":
          _a_recorded_gusty_wind_keeps_the_bar_and_costs_no_rejected_steps}


@pytest.fixture(scope="module")
def heavy(request: pytest.FixtureRequest) -> dict:
    """The selected tests of :data:`_HEAVY` run two at a time in forked children
    (:func:`forked.fork_tests`: independent CPU-bound runs, no deadline; 56 s one by one at
    load ~4)."""
    return fork_tests(request, _HEAVY)


@needs_gcc
@pytest.mark.parametrize("seed", [1, 2])
def test_three_link_rope_with_three_different_link_angles(seed, heavy, request):
    outcome(heavy[case_key(request.node)])


@needs_gcc
def test_one_link_swung_wide_in_both_planes(heavy, request):
    outcome(heavy[case_key(request.node)])


@needs_gcc
def test_shipped_eight_link_chain_started_in_all_modes(heavy, request):
    outcome(heavy[case_key(request.node)])


@needs_gcc
def test_inteco_with_its_stiff_coulomb_friction(heavy, request):
    outcome(heavy[case_key(request.node)])


@needs_gcc
def test_a_recorded_gusty_wind_keeps_the_bar_and_costs_no_rejected_steps(heavy, request):
    outcome(heavy[case_key(request.node)])


@pytest.mark.slow  # 5 s CPU, 30 s wall on the loaded machine (the rtol 1e-11 reference)
def test_four_rope_block_in_sway_and_twist_over_20_s(heavy, request):
    outcome(heavy[case_key(request.node)])


def test_multi_rope_block_runs_on_pinocchio_to_the_same_bar():
    """Constraint dynamics are not in the twin: the Pinocchio path, with the same error control
    (5 s, the block displaced in both directions). Measured: hook 1.2e-6 mm, joints 7e-6."""
    crane = load("shipyard_gantry_2rope")
    q0 = {"block_x": 0.2, "block_y": -0.1}
    hook, joints, info = _errors(crane, q0, duration=5.0)
    assert info["engine"] == "pinocchio" and "loop closures" in info["engine_note"]
    assert hook < HOOK_BAR and joints < JOINT_BAR, (hook, joints)


# ------------------------------------------------------------------------ the two engines


class _HoldPosition:
    """A PD law on the gantry and trolley at 10 Hz that records when it is called."""

    control_dt = 0.1

    def __init__(self, crane) -> None:
        self.iv = crane.actuator_v_indices
        self.calls: list[float] = []

    def __call__(self, t, q, v, wind):
        self.calls.append(t)
        return -2e4 * q[self.iv] - 6e4 * v[self.iv]


@needs_gcc
@pytest.mark.parametrize("wind, tol, bar", [
    ("const:6@60", 1e-10, 1e-9),               # measured 1.2e-14 m: rounding (the twin's FMAs)
    ("gust:6:8:t0=1:rise=2@60", 1e-10, 1e-8),  # measured 1.2e-10 m (1.4e-7 first order)
    ("gust:6:8:t0=1:rise=2@60", None, 1e-7),   # the defaults: measured 6.4e-9 m (1.8e-6)
])
def test_compiled_closed_loop_equals_the_pinocchio_path(wind, tol, bar):
    """The same controller, wind and start in the compiled twin and in ``CraneDynamics.rhs``.
    In a steady wind they agree to rounding error. A gust travels with the mean wind, so it
    differs from point to point: the Pinocchio path evaluates it at each stage's own drag-body
    positions, the compiled path at positions extrapolated over the step to second order
    (``p + c h ṗ + ½ (c h)² p̈``), which differ by O(h³): 1.2e-10 m at rtol = 1e-10 (the first-
    order extrapolation: 1.4e-7 m), far below the 0.1 mm bar."""
    crane = _gantry_with_links(2)
    q0 = _multimode_start(crane, 6, 0.1)
    kw = {"wind": wind, "duration": 4.0, "q0": q0}
    if tol is not None:
        kw |= {"rtol": tol, "atol": tol / 10}
    fast = simulate(crane, _HoldPosition(crane), engine="compiled", **kw)
    slow = simulate(crane, _HoldPosition(crane), engine="pinocchio", **kw)
    assert fast.info["engine"] == "compiled" and slow.info["engine"] == "pinocchio"
    assert np.max(np.linalg.norm(fast.hook - slow.hook, axis=1)) < bar
    np.testing.assert_allclose(fast.q, slow.q, atol=bar)
    np.testing.assert_allclose(fast.u, slow.u, rtol=1e-6, atol=bar * 1e5)
    np.testing.assert_allclose(fast.energy, slow.energy, rtol=1e-9)
    np.testing.assert_allclose(fast.wind, slow.wind, atol=bar)


@needs_gcc
def test_rows_are_interpolated_not_steps_and_instants_are_boundaries(tmp_path):
    """``sample_dt`` changes the rows, never the steps; every controller instant is a step
    boundary at a multiple of ``control_dt``."""
    crane = load("shipyard_gantry")
    kw = {"wind": "const:8@90", "duration": 3.0, "q0": {"rope_1_sway_x": 0.1}}
    ctrl_a, ctrl_b = _HoldPosition(crane), _HoldPosition(crane)
    coarse = simulate(crane, ctrl_a, sample_dt=0.05, **kw)
    fine = simulate(crane, ctrl_b, sample_dt=0.01, **kw)
    assert coarse.info["steps"] == fine.info["steps"]
    assert len(fine) == 301 and len(coarse) == 61
    np.testing.assert_allclose(fine.q[::5], coarse.q, atol=1e-13)
    np.testing.assert_allclose(ctrl_a.calls, np.arange(30) * 0.1, atol=1e-12)
    assert coarse.info["steps"] >= 30  # at least one step per control interval


class _EveryStep(_HoldPosition):
    """The PD law with no sample time: called after every accepted step."""

    control_dt = None


@needs_gcc
def test_controller_without_sample_time_runs_every_step_on_both_engines():
    """A controller with no sample time is asked after every accepted step (the C driver
    stops after one step): the two engines agree in a steady wind to rounding error."""
    crane = load("shipyard_gantry")
    kw = {"wind": "const:8@90", "duration": 2.0, "q0": {"rope_1_sway_x": 0.1}}
    fast_ctrl, slow_ctrl = _EveryStep(crane), _EveryStep(crane)
    fast = simulate(crane, fast_ctrl, engine="compiled", **kw)
    slow = simulate(crane, slow_ctrl, engine="pinocchio", **kw)
    assert fast.info["engine"] == "compiled" and fast.info["steps"] == slow.info["steps"]
    assert len(fast_ctrl.calls) == fast.info["steps"]  # the start and after each step but the last
    np.testing.assert_allclose(fast_ctrl.calls, slow_ctrl.calls, atol=1e-12)
    np.testing.assert_allclose(fast.q, slow.q, atol=1e-9)


class _BrokenAloft(WindField):
    """A height profile whose batched lookup fails once the run is under way."""

    def velocity(self, t, z=10.0):
        return np.array([0.5 * float(z), 0.0])

    def velocity_along(self, times, points):
        if np.max(times) > 0.5:
            raise ValueError("lattice lookup out of range")
        return super().velocity_along(times, points)


@needs_gcc
def test_wind_error_inside_the_compiled_loop_is_a_simulation_error():
    """The C driver asks Python for the stage winds of a varying field; an error there stops the
    run with a SimulationError that names it (not a crash, not a silent zero wind)."""
    crane = load("shipyard_gantry")
    with pytest.raises(SimulationError, match=r"wind could not be evaluated at t = 0\.\d+ s: "
                                              r"lattice lookup out of range"):
        simulate(crane, wind=_BrokenAloft(), duration=2.0, engine="compiled")


@needs_gcc
def test_the_c_driver_refuses_a_state_or_batch_it_cannot_read_by_address():
    """The driver reads and writes the interval state by address, and the batched outputs read
    the states so: another dtype, a strided view or a wrong length is a SimulationError before
    any C runs (not memory read out of bounds)."""
    from crane_pin.simulation.compiled import CompiledStepper

    stepper = CompiledStepper(load("inteco_3d_crane"), None, 1e-6, 1e-8, 1.2, 0.01)
    size, u = 2 * stepper.nx + 4, np.zeros(stepper.nu)
    for bad in (np.zeros(size, dtype=np.float32), np.zeros(2 * size)[::2], np.zeros(size - 1)):
        with pytest.raises(SimulationError, match="writable contiguous float64"):
            stepper.segment(bad, u, 0.1, 0.01, 100, False, True)
    with pytest.raises(SimulationError, match="outputs need states"):
        stepper.outputs(np.zeros((3, stepper.nx + 1)))
    assert stepper.outputs(np.zeros((2, stepper.nx))).shape == (2, 6)


@needs_gcc
def test_the_c_driver_samples_the_run_as_the_kept_steps_would():
    """With the sample times bound the C driver writes each sample from its step's continuous
    extension as it goes and keeps only ``[t, h]`` of the steps; the samples are the very numbers
    :meth:`AdaptiveRun.sample` gives from the kept dense coefficients (same rule at a step
    boundary, same arithmetic), and the steps are the same."""
    from crane_pin.dynamics import CraneDynamics
    from crane_pin.simulation.compiled import CompiledStepper
    from crane_pin.simulation.dopri import integrate
    from crane_pin.simulation.simulate import ATOL, RTOL, initial_state
    from crane_pin.wind.constant import ConstantWind

    crane = _gantry_with_links(2)
    q, v = initial_state(crane, _multimode_start(crane, 3, 0.1), None)
    dyn, ctrl = CraneDynamics(crane), _HoldPosition(crane)
    ts = np.linspace(0.0, 3.0, 151)  # every 20 ms: samples on the 0.1 s instants too

    def run(sample_times):
        stepper = CompiledStepper(crane, ConstantWind(6.0, 60.0), RTOL, ATOL, dyn.drag.rho,
                                  dyn.friction.coulomb_velocity)
        return integrate(stepper, np.concatenate([q, v]), 3.0,
                         lambda t, x: ctrl(t, x[:crane.nq], x[crane.nq:], None), 0.1, False,
                         RTOL, ATOL, 0.1, sample_times=sample_times)

    sampled, kept = run(ts), run(None)
    assert sampled.dense is None and kept.samples is None
    np.testing.assert_array_equal(sampled.t, kept.t)
    np.testing.assert_array_equal(sampled.samples, kept.sample(ts))
    with pytest.raises(SimulationError, match="kept no continuous extension"):
        sampled.sample(ts)


@needs_gcc
def test_a_library_recorded_by_other_code_is_rebuilt_not_loaded(tmp_path):
    """The cache index maps a key to a library; a process running an older compiled.py could
    record its library under the key of the file on disk. The library says which code wrote it
    (``crane_driver_abi``): one that does not match is rebuilt, never driven with another
    layout."""
    from crane_pin.simulation import compiled
    from crane_pin.symbolic.codegen import compile_source, known_library, remember_library

    crane = load("shipyard_gantry")
    stale = compile_source("stale_engine", "long long crane_driver_abi(void) { return 1; }",
                           tmp_path)
    key = compiled._library_key(crane, 1.2, 0.01)
    remember_library(key, stale, tmp_path)
    _, _, lib = compiled._build_kernels(crane, 1.2, 0.01, tmp_path)
    assert compiled._library_abi(lib) == compiled.engine_abi() != 1
    assert known_library(key, tmp_path) not in (None, stale)
