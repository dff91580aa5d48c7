"""Every shipped crane under every controller; the chain and multi-rope MPC arrive; MPC options.

The closed-loop arrival runs switch the solve deadline off (``max_wall_ms=inf``): they check
what the controller does, and a loaded test machine must not turn them into fallback tests. The
MPCs here run uncompiled (``compile_stage=False``, CasADi's virtual machine): gcc builds of every
problem shape would cost more than the short runs themselves.
"""

from __future__ import annotations

import numpy as np
import pytest
from forked import fork_map, outcome
from typer.testing import CliRunner

from crane_pin.analysis.equilibrium import equilibrium
from crane_pin.cli.app import app
from crane_pin.description.shipped import shipped_crane_names
from crane_pin.exceptions import ControllerError
from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.simulation.metrics import closed_loop_stats
from crane_pin.wind import ConstantWind
from mpc import make_controller
from mpc.crane.baselines import CONTROLLERS
from mpc.crane.config import load_mpc_config, mpc_options
from mpc.crane.controller import CraneMPC
from mpc.crane.model import multirope_modes, pendulum_model, pendulum_period
from mpc.nmpc.stats import Progress, RunStats, SolveStats

UNCOMPILED = {"compile_stage": False}


def _target(crane):
    return (0.2, 0.1) if crane.name.startswith("inteco") else (3.0, 1.0)


@pytest.mark.parametrize("name", shipped_crane_names())
def test_no_controller_crashes_on_any_shipped_crane(name):
    crane = load(name)
    wind = ConstantWind(1.0 if name.startswith("inteco") else 8.0, direction_deg=30.0)
    for kind in CONTROLLERS:
        kw = {"N": 10, "nmpc_options": UNCOMPILED} if kind.startswith("mpc") else {}
        ctrl = make_controller(kind, crane, _target(crane), forecast="persistence", **kw)
        traj = simulate(crane, ctrl, wind, duration=0.5)
        assert np.all(np.isfinite(traj.q)) and np.all(np.isfinite(traj.u)), kind
        assert traj.info["controller_stats"]["solves"] >= 1, kind


def test_multirope_period_and_modes_from_the_constrained_model():
    """Parallel ropes sway like one rope of the drop (√(g/24) at 25 m to the centre of mass
    with the block's half height 1 m; the ropes' own mass and, for two ropes in one plane, the
    block's roll shift it by < 1 %); four ropes at the corners of a 2 × 2 m square twist at
    ω_ψ² = m g r² / (h I_z) (the README's closed form)."""
    for name in ("shipyard_gantry_2rope", "shipyard_gantry_4rope"):
        crane = load(name)
        modes = multirope_modes(crane)
        np.testing.assert_allclose(modes.sway, np.sqrt(9.81 / 24.0), rtol=1e-2)
        assert pendulum_period(crane) == pytest.approx(2 * np.pi / modes.sway.min())
    four = multirope_modes(load("shipyard_gantry_4rope"))
    m, r2, h, i_z = 20000.0, 2.0, 24.0, 20000.0 * (9.0 + 9.0) / 12
    assert four.twist == pytest.approx(np.sqrt(m * 9.81 * r2 / (h * i_z)), rel=5e-3)


def test_multirope_reduced_model_state_and_hook_match_the_plant():
    crane = load("shipyard_gantry_4rope")
    pm = pendulum_model(crane)
    assert pm.nx == 10 and pm.twist_v == 9
    from crane_pin.dynamics.constrained import assemble, dynamics_for

    q = crane.q0.copy()
    q[crane.q_index("block_x")] = 0.4
    q[crane.q_index("block_yaw")] = 0.03
    q = assemble(dynamics_for(crane), q, fixed=("block_x",), tol=1e-9)
    x = pm.state(q, np.zeros(crane.nv))
    # the block moves on a circle of the rope drop (24 m), the equivalent pendulum's length is
    # g/ω² (23.8 m, the ropes' mass): the two agree to second order in the 0.4 m displacement
    np.testing.assert_allclose(pm.hook(x).full().ravel(), crane.hook_position(q), atol=2e-5)
    np.testing.assert_allclose(pm.sway(x).full().ravel()[:2], crane.sway_angles(q), atol=1e-6)
    assert x[4] == pytest.approx(crane.hook_twist(q), abs=1e-12)


# The chain runs the model ``auto`` picks for it (measured: 10 s CPU for the 45 s run on the
# reduced pendulum, the RK4 plant at 25 ms steps; the earlier 460 s was the full twin).
def _arrives(name: str) -> None:
    crane = load(name)
    target = (6.0, 1.0)
    ctrl = CraneMPC(crane, target, forecast="persistence", max_wall_ms=np.inf,
                    nmpc_options=UNCOMPILED)
    summary_reason = ctrl.model_reason
    if name.endswith("chain"):  # the full twin misses the deadline of the control period
        assert ctrl.model.name.startswith("pendulum") and "chain" in summary_reason
    else:
        assert ctrl.model.name.startswith("pendulum") and "ropes" in summary_reason
    # fixed-step RK4 plant: the test is about the controller, and dopri5 on the chain's stiff
    # top-link mode costs more than the MPC
    traj = simulate(crane, ctrl, ConstantWind(6.0, direction_deg=30.0), duration=45.0,
                    integrator="rk4")
    end = ctrl.task.profile(0.0, crane.q0[ctrl.task.iq]).end_time
    stats = closed_loop_stats(traj, crane, target, settle_from=end)
    assert stats["arrival_time_s"] is not None
    assert stats["constraint_violations"] == 0
    assert traj.info["controller_stats"]["model_reason"] == summary_reason


def _holds(name: str, direction: float) -> None:
    """Started at rest in the plant's 12 m/s drag equilibrium and told to keep the hook where it
    hangs, the MPC (persistence forecast) keeps it within 1 cm: the reduced model's drag
    equilibrium, its twist in the cross wind (90°, 0.15 rad) and the sway reference ``θ_qs`` are
    the plant's (measured: 1-4 mm over the last 5 s of 40; with the drag lumped by moments
    about the pivot and the rigid-pendulum ``θ_qs`` the hook drifted 0.10 m short of the target
    along the wind within 20 s, with the twist's inertia the block's own 2.1 cm across it)."""
    crane = load(name)
    wind = ConstantWind(12.0, direction_deg=direction)
    plant = equilibrium(crane, wind)
    target = plant.hook[:2]
    ctrl = CraneMPC(crane, target, forecast="persistence", max_wall_ms=np.inf,
                    nmpc_options=UNCOMPILED)
    traj = simulate(crane, ctrl, wind, duration=40.0, q0=plant.q, integrator="rk4")
    late = traj.t >= traj.t[-1] - 5.0
    error = np.linalg.norm(traj.hook[late, :2] - target, axis=1)
    assert error.max() < 0.01, f"{name}: hook {error.max():.4f} m off its target"


_CLOSED_LOOPS = {"test_chain_and_multirope_mpc_arrive_at_their_target": _arrives,
                 "test_multirope_mpc_holds_the_hook_on_target_in_steady_wind": _holds}


@pytest.fixture(scope="module")
def closed_loops(request: pytest.FixtureRequest) -> dict:
    """The outcome of each deadline-free closed loop of the two tests below that pytest
    selected, by ``(test name, params)``: run two at a time in forked children
    (:func:`forked.fork_map`, the second core; 31 s of runs one by one), each with its
    assertions, so that each test raises its own run's failure."""
    cases = [(item.originalname, tuple(item.callspec.params.values()))
             for item in request.session.items
             if item.path == request.path and item.originalname in _CLOSED_LOOPS]
    runs = fork_map(lambda case: _CLOSED_LOOPS[case[0]](*case[1]), cases,
                    return_exceptions=True)
    return dict(zip(cases, runs))


@pytest.mark.parametrize("name", ["shipyard_gantry_chain", "shipyard_gantry_2rope",
                                  "shipyard_gantry_4rope"])
def test_chain_and_multirope_mpc_arrive_at_their_target(name, closed_loops):
    outcome(closed_loops["test_chain_and_multirope_mpc_arrive_at_their_target", (name,)])


@pytest.mark.parametrize("name, direction", [("shipyard_gantry_2rope", 0.0),
                                             ("shipyard_gantry_4rope", 0.0),
                                             ("shipyard_gantry_4rope", 90.0)])
def test_multirope_mpc_holds_the_hook_on_target_in_steady_wind(name, direction, closed_loops):
    outcome(closed_loops["test_multirope_mpc_holds_the_hook_on_target_in_steady_wind",
                         (name, direction)])


def test_mpc_config_file_is_validated_naming_file_field_and_value(tmp_path):
    good = tmp_path / "mpc.yaml"
    good.write_text("horizon: 30\ncontrol_period: 0.05\nmodel: pendulum\nsolver: sqp\n"
                    "weights: {sway: 4.0, input_rate: 2}\n"
                    "constraints: {sway_limit: 0.05, speed_margin: 0.9}\n")
    assert load_mpc_config(good) == {"N": 30, "dt": 0.05, "model": "pendulum", "solver": "sqp",
                                     "weights": {"sway": 4.0, "input_rate": 2.0},
                                     "sway_limit": 0.05, "speed_margin": 0.9}
    assert mpc_options(good, model="twin", horizon=12)["model"] == "twin"
    for text, value in (("none", "none"), ("auto", "auto"), ("[1, 1, 2, 4]", (1, 1, 2, 4))):
        good.write_text(f"move_blocking: {text}\n")
        assert load_mpc_config(good) == {"nmpc_options": {"move_blocking": value}}
    for text, needle in [("horizon: 0\n", "'horizon' must lie in [1, 1000], got 0"),
                         ("horizon: 2.5\n", "'horizon' must be an integer, got 2.5"),
                         ("model: full\n", "'model' must be one of auto, twin, pendulum, got "
                                           "'full'"),
                         ("weights: {sway: -1}\n", "'weights.sway' must lie in [0, inf], got -1"),
                         ("weights: {swey: 1}\n", "unknown field(s) ['swey'] in 'weights'"),
                         ("constraints: {speed_margin: 1.5}\n", "'constraints.speed_margin'"),
                         ("horizn: 3\n", "unknown field(s) ['horizn']"),
                         ("move_blocking: [2, 0]\n", "'move_blocking' must be auto, none or a "
                                                     "list of positive integers"),
                         ("move_blocking: some\n", "'move_blocking' must be one of auto, none"),
                         ("- 1\n", "'(top level)' must be a mapping")]:
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(ControllerError) as err:
            load_mpc_config(bad)
        assert str(bad) in str(err.value) and needle in str(err.value), str(err.value)
    with pytest.raises(ControllerError, match="--solver"):
        mpc_options(solver="osqp")
    blocks = tmp_path / "blocks.yaml"
    blocks.write_text("move_blocking: [1, 1, 2, 4, 8, 8, 16]\n")  # 40 intervals
    assert mpc_options(blocks)["nmpc_options"]["move_blocking"] == (1, 1, 2, 4, 8, 8, 16)
    for kw, needle in (({"horizon": 20}, "--horizon is N = 20"), ({}, "field 'horizon' is N = 30")):
        if not kw:
            blocks.write_text("horizon: 30\nmove_blocking: [1, 1, 2, 4, 8, 8, 16]\n")
        with pytest.raises(ControllerError) as err:
            mpc_options(blocks, **kw)
        assert str(blocks) in str(err.value) and "'move_blocking'" in str(err.value)
        assert needle in str(err.value), str(err.value)


def test_cli_states_the_model_and_prints_solve_times_and_fallbacks(tmp_path):
    out = tmp_path / "run.csv"
    cfg = tmp_path / "mpc.yaml"
    cfg.write_text("horizon: 15\ndeadline_ms: 1000000\n")
    result = CliRunner().invoke(app, ["simulate", "shipyard_gantry", "--duration", "1.0",
                                      "--controller", "mpc", "--target", "3,0", "--forecast",
                                      "persistence", "--mpc-config", str(cfg), "--mpc-model",
                                      "pendulum", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "prediction model pendulum:shipyard_gantry" in result.output
    assert "N = 15" in result.output
    assert "solve time median" in result.output and "0 fallbacks" in result.output
    bad = CliRunner().invoke(app, ["simulate", "shipyard_gantry", "--controller", "lqr",
                                   "--target", "3,0", "--horizon", "5", "-o", str(out)])
    assert bad.exit_code == 2 and "--horizon only apply" in bad.output


def test_progress_line_reports_time_solves_and_fallbacks():
    lines: list[str] = []
    progress = Progress(lines.append, duration=20.0, after_s=0.0, every_s=0.0)
    stats = RunStats()
    for k in range(4):
        stats.append(SolveStats("rti", k != 2, 1, 1.0, k == 2))
        progress(5.0 * k, stats)
    assert len(lines) == 4
    assert "t = 15.0 / 20 s (75 %)" in lines[-1] and "1 fallbacks" in lines[-1]
    assert "4 solves" in lines[-1]
