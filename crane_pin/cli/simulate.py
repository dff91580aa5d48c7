"""``crane-pin simulate``: one run of a crane in wind, written as CSV or ``.npz``."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from crane_pin.cli.app import PACKAGE_DIR_HELP, app, echo, load_crane, parse_floats, user_errors
from crane_pin.dynamics.carriages import CARRIAGE_MODES, carriage_events
from crane_pin.dynamics.constrained import dynamics_for
from crane_pin.exceptions import SimulationError
from crane_pin.io import write_text
from crane_pin.sensors import PRESETS as SENSOR_PRESETS
from crane_pin.sensors import load_sensor_config
from crane_pin.simulation import simulate as run_simulation
from crane_pin.simulation.simulate import assembled_start, initial_state
from crane_pin.wind import WIND_SPEC_HELP, parse_wind_spec
from crane_pin.wind.forecast import FORECASTER_NAMES, parse_forecast_spec

#: ``--controller`` help; the choices are :data:`mpc.crane.baselines.CONTROLLERS`, imported only
#: when a controller runs (start-up time); tests/test_laws.py checks the two agree.
CONTROLLER_HELP = ("none|trapezoid|shaper|lqr|mpc|mpc-nopreview (trapezoid: unshaped move with "
                   "PD tracking).")
#: Starts of ``--start``: the URDF's initial position, or at rest in the drag equilibrium.
STARTS = ("urdf", "equilibrium")
#: Forecast names of ``--forecast`` (the registry of :mod:`crane_pin.wind.forecast`).
FORECASTS = FORECASTER_NAMES


def parse_target(text: str | None) -> tuple[float, float] | None:
    """``"X,Y"`` → ``(x, y)`` [m]."""
    if text is None:
        return None
    parts = text.split(",")
    try:
        x, y = (float(p) for p in parts)
    except ValueError:
        raise SimulationError(f"--target expects X,Y in metres, got {text!r}") from None
    return x, y


#: |λ| h where classical RK4's stability region ends on the imaginary axis (2√2).
RK4_LIMIT = 2.83


def step_warning(crane, dt: float) -> str | None:
    """A sentence if ``dt`` [s] lies beyond RK4's stability limit for the crane hanging at rest
    (the largest eigenvalue of its linearisation), else None."""
    import numpy as np

    from crane_pin.simulation.integrators import jacobian_eigenvalues

    dyn = dynamics_for(crane)
    rest = np.concatenate([crane.q0, np.zeros(crane.nv)])
    rest[[crane.q_index(j) for j in crane.roles.rope_joints]] = 0.0
    lam = jacobian_eigenvalues(lambda x: dyn.rhs(0.0, x, np.zeros(dyn.nu), None), rest)
    radius = float(np.max(np.abs(lam)))
    if radius * dt <= RK4_LIMIT:
        return None
    return (f"--dt {dt:g} s is beyond RK4's stability limit for this crane "
            f"({RK4_LIMIT / radius:.3g} s, fastest mode |λ| = {radius:.3g} 1/s): the run may grow "
            "without bound")


@app.command("simulate", epilog="\b\n" + WIND_SPEC_HELP)
@user_errors
def simulate(
    crane: str = typer.Argument(..., help="Shipped crane name or URDF path."),
    duration: float = typer.Option(20.0, "--duration", help="Simulated time [s]."),
    dt: float = typer.Option(None, "--dt", help="Fixed RK4 step [s] (selects --integrator rk4; "
                             "default for rk4: from the crane's fastest mode)."),
    integrator: str = typer.Option(None, "--integrator", help="dopri5 (error-controlled "
                                   "Dormand-Prince 5(4), the default) or rk4 (fixed step)."),
    rtol: float = typer.Option(None, "--rtol", help="Relative tolerance of dopri5 "
                               "(default 1e-7)."),
    atol: float = typer.Option(None, "--atol", help="Absolute tolerance of dopri5 [SI units "
                               "of the state] (default 1e-8)."),
    sample_dt: float = typer.Option(None, "--sample-dt", help="Spacing of the trajectory's "
                                    "rows [s] (default 0.05, or the control sample time if "
                                    "shorter; rk4: every step)."),
    q0: list[str] = typer.Option(None, "--q0", help="Initial joint position JOINT=VALUE "
                                 "[m or rad], repeatable."),
    start: str = typer.Option("urdf", "--start", help="urdf (default: the URDF's "
                              "initial_position, hanging straight) | equilibrium (at rest in "
                              "the drag equilibrium of the wind at t = 0, as the demo starts; "
                              "travel axes where --q0 puts them)."),
    v0: list[str] = typer.Option(None, "--v0", help="Initial joint velocity JOINT=VALUE, "
                                 "repeatable."),
    wind: str = typer.Option(None, "--wind", help="Wind SPEC (see below), e.g. const:12@90."),
    role: list[str] = typer.Option(None, "--role", help="ROLE=NAME for URDFs with other "
                                   "names (gantry, trolley, hoist, hook), repeatable."),
    package_dir: list[Path] = typer.Option(None, "--package-dir", help=PACKAGE_DIR_HELP),
    carriages: str = typer.Option("free", "--carriages", help="free (default: only motor "
                                  "force and friction) | braked (brakes hold the travel axes "
                                  "where they start; brake force in carriage_force_* columns) | "
                                  "driven (the drives hold position within their force and "
                                  "speed limits). braked/driven add rail-end buffers at the "
                                  "URDF travel limits."),
    controller: str = typer.Option("none", "--controller",
                                   help=CONTROLLER_HELP),
    target: str = typer.Option(None, "--target", help="Hook target X,Y [m] for the "
                               "controller."),
    forecast: str = typer.Option("perfect", "--forecast",
                                 help="Wind forecast the MPC uses: " + "|".join(FORECASTS)
                                      + " with options, e.g. upwind:150:noise=0.3:rate=10 "
                                      "(sensor 150 m upwind), kalman:ti=0.15; none = no "
                                      "preview."),
    sensors: str = typer.Option("ideal", "--sensors",
                                help="|".join(SENSOR_PRESETS) + "|FILE.yaml: what the "
                                     "controller measures; other than ideal, an EKF estimates "
                                     "the state and the wind (est_* columns in the output)."),
    mpc_config: Path = typer.Option(None, "--mpc-config", help="MPC settings FILE.yaml: "
                                    "horizon, control_period, deadline_ms, model, solver, "
                                    "move_blocking, weights, constraints (see the README)."),
    mpc_model: str = typer.Option(None, "--mpc-model", help="MPC prediction model: auto "
                                  "(default: per crane, stated on the console)|twin|pendulum."),
    solver: str = typer.Option(None, "--solver", help="MPC solver: sqp-rti (default)|sqp|"
                               "ipopt|fatrop."),
    horizon: int = typer.Option(None, "--horizon", help="MPC shooting intervals N (default "
                                "40, one per control period)."),
    stats: Path = typer.Option(None, "--stats", help="Write closed-loop metrics as JSON "
                               "(against --target, or the hook's start when none is given)."),
    output: Path = typer.Option(Path("run.csv"), "-o", "--output",
                                help="Trajectory file, .csv or .npz."),
) -> None:
    """Simulate a crane (optionally under a controller) and write the trajectory."""
    if output.suffix not in (".csv", ".npz"):
        raise SimulationError(f"-o {output}: the trajectory file must end in .csv or .npz")
    for path in (output, stats):
        if path is not None and not path.resolve().parent.is_dir():
            raise SimulationError(f"{path}: the folder {path.parent} does not exist")
    if controller != "none":  # the one controller that needs no mpc import to be known
        from mpc.crane.baselines import CONTROLLERS

        if controller not in CONTROLLERS:
            raise SimulationError(f"--controller {controller!r}: choose one of "
                                  f"{', '.join(CONTROLLERS)}")
    parse_forecast_spec(forecast)
    sensor_config = load_sensor_config(sensors)
    the_crane = load_crane(crane, role, package_dir)
    wind_field = parse_wind_spec(wind) if wind else None
    given_q = parse_floats(q0, "--q0")
    if start not in STARTS:
        raise SimulationError(f"--start {start!r}: choose one of {', '.join(STARTS)}")
    if start == "equilibrium":
        from crane_pin.analysis.equilibrium import equilibrium_start

        ropes = equilibrium_start(the_crane, wind_field,
                                  q=initial_state(the_crane, given_q, None)[0])
        clash = sorted(set(ropes) & set(given_q))
        if clash:
            raise SimulationError(f"--q0 {clash[0]}: --start equilibrium solves the rope "
                                  f"angles{' and the block' if the_crane.closures else ''}; "
                                  "give only travel axes with --q0")
        given_q.update(ropes)
    # A multi-rope start is put on the rope loops first (or refused, exit 2), and said so.
    start_q, start_v, assembly = assembled_start(the_crane, given_q,
                                                 parse_floats(v0, "--v0"))
    if assembly is not None and (assembly.initial_gap > 0 or v0):
        echo(assembly.summary())
    goal = parse_target(target)
    if carriages not in CARRIAGE_MODES:
        raise SimulationError(f"--carriages {carriages!r}: choose one of "
                              f"{', '.join(CARRIAGE_MODES)}")
    if carriages != "free" and controller != "none":
        raise SimulationError(f"--carriages {carriages} holds the travel axes where they start; "
                              f"with --controller {controller} the controller drives them (use "
                              "--carriages free)")
    carriage_dyn = None
    if carriages != "free":
        carriage_dyn = dynamics_for(the_crane, carriages=carriages)
        carriage_dyn.carriages.engage(start_q)
    if controller != "none" and goal is None:
        raise SimulationError(f"--controller {controller} needs --target X,Y")
    if not sensor_config.ideal and goal is None:
        raise SimulationError(f"--sensors {sensors}: the estimator feeds a controller; give "
                              "--controller and --target X,Y")
    is_mpc = controller in ("mpc", "mpc-nopreview")
    given = [f for f, v in (("--mpc-config", mpc_config), ("--mpc-model", mpc_model),
                            ("--solver", solver), ("--horizon", horizon)) if v is not None]
    if given and not is_mpc:
        raise SimulationError(f"{', '.join(given)} only apply to --controller mpc|mpc-nopreview")
    ctrl = None
    if goal is not None:
        from mpc import make_controller  # the CLI is the one place that ties mpc in
        from mpc.crane.config import mpc_options
        from mpc.nmpc.stats import Progress, solve_line

        mpc_kw = {}
        if is_mpc:
            mpc_kw = mpc_options(mpc_config, mpc_model, solver, horizon)
            mpc_kw["progress"] = Progress(echo, duration)

        ctrl = make_controller(controller, the_crane, goal, forecast=forecast,
                               sensors=sensor_config, **mpc_kw)
        described = getattr(ctrl, "describe", None)
        if described is not None:
            echo(described())
    if dt is not None:
        warning = step_warning(the_crane, dt)
        if warning:
            echo(f"warning: {warning}")
    traj = run_simulation(the_crane, controller=ctrl, wind=wind_field, duration=duration, dt=dt,
                          dynamics=carriage_dyn,
                          q0=start_q, v0=start_v, integrator=integrator, rtol=rtol, atol=atol,
                          sample_dt=sample_dt)
    traj.info["wind_spec"] = wind
    held = carriage_dyn.carriages if carriage_dyn is not None else None
    if held is not None:
        traj.info["carriage_force"] = {
            "roles": list(held.modes),
            "values": held.forces_along(traj.q, traj.v).tolist()}
    # the run's own check reads it between wide rows too; a loaded record has only its rows
    events = traj.info.get("carriage_events")
    if events is None:
        events = carriage_events(the_crane, traj.t, traj.q, traj.v, traj.u, held)
    for event in events:
        echo(f"warning: {event}")
    traj.save(output)
    from crane_pin.simulation.metrics import quasi_static_angles

    sway = traj.metrics(equilibrium=quasi_static_angles(the_crane, traj))
    echo(f"wrote {output}: {len(traj)} samples, dt = {traj.info['dt']:.4g} s, "
         f"{traj.info['real_time_factor']:.3g}x real time, peak sway angle "
         f"{sway['sway_angle_peak_rad']:.4f} rad from vertical, "
         f"{sway['sway_about_equilibrium_peak_rad']:.4f} rad about the drag equilibrium")
    if "controller_stats" in traj.info:
        echo(solve_line(traj.info["controller_stats"]))
    if stats is not None:
        from crane_pin.simulation.metrics import closed_loop_stats

        # Without a target the job is to hold the load where it started.
        hold = goal if goal is not None else tuple(traj.hook[0, :2])
        summary = closed_loop_stats(traj, the_crane, hold, controller=controller)
        write_text(stats, json.dumps(summary, indent=2))
        echo(f"wrote {stats}")
