"""The spatial wind field ``w(t, p)``: coherent turbulence advected with the mean wind, travelling
gusts and records, and the simulator reading the field at each drag body."""

from __future__ import annotations

import copy
import pickle
import shutil

import numpy as np
import pytest
from scipy import signal

from crane_pin import load
from crane_pin.dynamics.forward import CraneDynamics
from crane_pin.exceptions import WindSpecError
from crane_pin.simulation.simulate import simulate
from crane_pin.simulation.winds import check_wind_memory, reach_path
from crane_pin.wind import GustWind, RecordedWind, TurbulentWind, kernel, parse_wind_spec
from crane_pin.wind.base import advection_lead

DT = 0.1
TIMES = np.arange(0.0, 3600.0, DT)


def _series(field, point: np.ndarray, times: np.ndarray = TIMES) -> np.ndarray:
    return field.velocity_along(times, np.tile(point, (len(times), 1)))


def _peak_lag(a: np.ndarray, b: np.ndarray, max_lag: float = 30.0) -> float:
    """Lag τ [s] maximising the cross-correlation Σ a(t) b(t − τ)."""
    a, b = a - a.mean(), b - b.mean()
    n, m = len(a), int(round(max_lag / DT))
    cc = np.fft.irfft(np.fft.rfft(a, 2 * n) * np.conj(np.fft.rfft(b, 2 * n)))
    lags = np.r_[np.arange(0, m + 1), np.arange(-m, 0)]
    return float(lags[np.argmax(np.r_[cc[: m + 1], cc[-m:]])] * DT)


def _axes(direction_deg: float) -> tuple[np.ndarray, np.ndarray]:
    rad = np.radians(direction_deg)
    e = np.array([np.cos(rad), np.sin(rad), 0.0])
    return e, np.array([-e[1], e[0], 0.0])


def test_the_reference_point_keeps_the_point_series_bit_for_bit():
    field = TurbulentWind(12.0, 0.15, seed=4, direction_deg=20.0)
    ref = field.reference_point
    np.testing.assert_array_equal(ref, [0.0, 0.0, 10.0])
    t = np.array([0.0, 12.34, 1800.05, 4000.0])
    expected = field.sample(t)
    points = np.vstack([ref, ref + [3.0, 1.0, 2.0]])  # a point off the reference beside it
    for k, tk in enumerate(t):
        assert np.array_equal(field.velocity_at(tk, points)[0], expected[k])
        assert np.array_equal(field.velocity(tk), expected[k])
    assert field.lattice is not None  # the other point did need the spatial field


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_along_wind_cross_correlation_peaks_at_distance_over_speed(seed):
    """30 m upwind at 12 m/s: the upwind point leads by 2.5 s (±10 %), with the default
    along-wind coherence decay."""
    field = TurbulentWind(12.0, 0.15, seed=seed, direction_deg=30.0)
    e, _ = _axes(30.0)
    ref = field.reference_point
    hook = _series(field, ref) @ e[:2]
    upwind = _series(field, ref - 30.0 * e) @ e[:2]
    assert _peak_lag(hook, upwind) == pytest.approx(30.0 / 12.0, rel=0.1)


def test_frozen_limit_is_a_pure_time_shift():
    """cohx=0: the point 150 m upwind (not on a node) sees the reference series 12.5 s early."""
    field = parse_wind_spec("kaimal:12:ti=0.15:seed=5:cohx=0:duration=600")
    ref = field.reference_point
    upwind = _series(field, ref - [152.5, 0.0, 0.0], TIMES[:3000])
    np.testing.assert_allclose(upwind, field.sample(TIMES[:3000] + 152.5 / 12.0), atol=1e-5)


def _coherence(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    nperseg = 1024
    f, c = signal.coherence(a, b, fs=1.0 / DT, nperseg=nperseg)
    return f, c, len(a) // nperseg  # independent segments (overlap not counted: conservative)


@pytest.mark.parametrize("separation", [5.0, 15.0])
def test_lateral_coherence_follows_the_model_within_the_sampling_error(separation):
    """Magnitude-squared coherence of the along-wind component across the wind vs the model
    ``exp(−2 a f Δ / U)``, averaged over frequency bands; the tolerance is four standard errors
    of the band mean (Carter: var γ̂² ≈ 2 γ² (1 − γ²)² / K for K segments) plus the bias
    ``(1 − γ²)² / K``."""
    field = TurbulentWind(10.0, 0.15, seed=7, direction_deg=-40.0)
    e, n = _axes(-40.0)
    ref = field.reference_point
    a = _series(field, ref) @ e[:2]
    b = _series(field, ref + separation * n) @ e[:2]
    f, c, k = _coherence(a, b)
    model = field.coherence(separation, f, "lateral") ** 2
    for lo, hi in ((0.01, 0.05), (0.05, 0.1), (0.1, 0.2)):
        band = (f >= lo) & (f < hi)
        g = model[band]
        bias = np.mean((1 - g) ** 2) / k
        err = np.sqrt(np.sum(2 * g * (1 - g) ** 2 / k)) / band.sum()
        assert abs(np.mean(c[band]) - np.mean(g) - bias) < 4 * err + 0.01, (lo, hi)


def test_a_lateral_pair_is_less_coherent_than_an_along_wind_pair():
    field = TurbulentWind(12.0, 0.15, seed=8)
    ref = field.reference_point
    hook = _series(field, ref)[:, 0]
    _, along, _ = _coherence(hook, _series(field, ref - [20.0, 0.0, 0.0])[:, 0])
    f, lateral, _ = _coherence(hook, _series(field, ref + [0.0, 20.0, 0.0])[:, 0])
    band = (f > 0.01) & (f < 0.1)
    assert np.mean(lateral[band]) < 0.5 * np.mean(along[band])


def test_a_node_does_not_depend_on_which_points_were_asked_for_first():
    a = TurbulentWind(12.0, 0.15, seed=9, duration=600.0)
    b = TurbulentWind(12.0, 0.15, seed=9, duration=600.0)
    p = np.array([[-12.0, 7.0, 18.0]])
    a.velocity_at(3.0, [[40.0, -30.0, 2.0]])
    np.testing.assert_array_equal(a.velocity_at(55.5, p), b.velocity_at(55.5, p))
    assert len(a.lattice) > len(b.lattice)


@pytest.mark.parametrize("z", [10.0, 40.0])
def test_the_spatial_field_keeps_the_turbulence_level_between_nodes(z):
    """On a node σ is the point series' within the sampling scatter; at a cell's centre, where
    plain interpolation would lose 19 % of σ at z = 10 m, the variance correction keeps it."""
    field = TurbulentWind(12.0, 0.15, seed=10, z=z)
    ref = field.reference_point
    on_node = _series(field, ref + [0.0, 10.0, 5.0])
    between = _series(field, ref + [2.5, 12.5, 2.5])
    assert on_node[:, 0].std() == pytest.approx(1.8, rel=0.05)
    assert between[:, 0].std() == pytest.approx(on_node[:, 0].std(), rel=0.04)
    assert between[:, 1].std() == pytest.approx(on_node[:, 1].std(), rel=0.06)
    assert between[:, 0].mean() == pytest.approx(12.0, abs=0.05)


@pytest.mark.parametrize("axis", [0, 1, 2, 3])
def test_the_field_is_c1_across_cell_faces_and_sample_times(axis):
    """The field has no kink (the piecewise-linear one had one at every face and sample, where
    the error-controlled integrator rejected steps): the slopes just either side of a cell face
    along ξ, η, ζ (axes 0-2, at a time between samples) or of a sample time (axis 3, between
    nodes) agree to far below the field's slope over the neighbouring cells or samples (the
    size of the linear field's kinks); and the field at a node and sample is the node's spline
    there."""
    field = TurbulentWind(12.0, 0.15, seed=11, direction_deg=25.0, duration=600.0)
    e, n = _axes(25.0)
    frame = np.array([e, n, [0.0, 0.0, 1.0]])  # rows: ξ, η, ζ in the world
    h, dt = field.spacing, field.dt
    base = np.array([1.3, 2.0, 1.6]) * h  # [m] wind frame, inside a cell on every axis
    t = 100.037 + base[0] / 12.0  # between samples at the probe's frozen time
    d = 1e-4 if axis < 3 else 1e-5
    span = 0.5 * (h if axis < 3 else dt)
    steps = np.array([-span, -d, 0.0, d, span])
    if axis < 3:
        face = base.copy()
        face[axis] = np.round(face[axis] / h) * h
        offsets = face[None, :] + steps[:, None] * np.eye(3)[axis]
        points = field.reference_point + offsets @ frame
        times = t + (offsets[:, 0] - base[0]) / 12.0  # the same frozen time: space varies only
    else:
        points = np.tile(field.reference_point + base @ frame, (5, 1))
        times = np.round(t / dt) * dt + (base[0] / 12.0) + steps
    far_left, left, at, right, far_right = field.velocity_along(times, points)
    jump = np.abs((right - at) - (at - left)) / d
    slope = np.abs(far_right - far_left).max() / (2 * span)  # over the neighbouring cells
    assert slope > 0.01
    assert jump.max() < 1e-3 * slope, (jump, slope)
    node = field.reference_point + (np.array([2.0, -1.0, 3.0]) * h) @ frame
    lattice = field.lattice
    k = 1234
    w = field.velocity_at(k * dt + 2.0 * h / 12.0, node[None, :])[0]
    row = lattice._index[(2, -1, 3)]
    # column j holds spline coefficient j - 1; at sample k the spline is (c[k-1] + 4 c[k] +
    # c[k+1]) / 6
    c = lattice.series[row].astype(float)
    uv = (c[:, k] + 4.0 * c[:, k + 1] + c[:, k + 2]) / 6.0
    np.testing.assert_allclose(w, uv @ lattice.axes, rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "spec", ["gust:10:+5:t0=20:rise=3@90", "const:10@90,gust:0:+5:t0=20:rise=3"]
)
def test_a_gust_reaches_a_point_upwind_earlier(spec):
    """50 m upwind of the reference point at 10 m/s: the gust peaks 5 s earlier (the sum travels
    with its total mean, so a pure gust term moves too)."""
    field = parse_wind_spec(spec)
    direction = np.array([0.0, 1.0]) if "@90" in spec.split(",")[0] else np.array([1.0, 0.0])
    t = np.arange(0.0, 40.0, 0.01)
    upwind = -50.0 * np.r_[direction, 0.0] + [0.0, 0.0, 25.0]
    speed_ref = np.hypot(*_series(field, np.zeros(3), t).T)
    speed_up = np.hypot(*_series(field, upwind, t).T)
    assert t[np.argmax(speed_ref)] == pytest.approx(23.0, abs=0.01)
    assert t[np.argmax(speed_up)] == pytest.approx(18.0, abs=0.01)
    downwind = _series(field, [0.0, 30.0, 5.0] if "@90" in spec else [30.0, 0.0, 5.0], t)
    assert t[np.argmax(np.hypot(*downwind.T))] == pytest.approx(26.0, abs=0.01)


def test_a_recorded_file_travels_at_its_mean_speed_along_its_mean_direction(tmp_path):
    t = np.arange(0.0, 60.0, 0.5)
    speed = 8.0 + 3.0 * np.exp(-(((t - 30.0) / 3.0) ** 2))
    path = tmp_path / "wind.csv"
    path.write_text("t,speed,direction\n" + "".join(f"{a},{b},135\n" for a, b in zip(t, speed)))
    field = parse_wind_spec(f"file:{path}")
    u, e = field.mean_speed_and_direction
    assert u == pytest.approx(np.trapezoid(speed, t) / 60.0 * 60.0 / (t[-1] - t[0]), rel=1e-9)
    np.testing.assert_allclose(e, [-np.sqrt(0.5), np.sqrt(0.5)])
    ref = np.array([5.0, -3.0, 20.0])
    field.reference_point = ref
    query = np.arange(10.0, 40.0, 0.1)
    upwind = ref - 40.0 * np.r_[e, 0.0]
    np.testing.assert_allclose(_series(field, upwind, query), field.sample(query + 40.0 / u),
                               rtol=1e-12)
    np.testing.assert_array_equal(_series(field, ref, query), field.sample(query))
    # the point series at the reference point is the file, as before
    assert isinstance(field, RecordedWind)


def test_velocity_at_and_along_reject_malformed_input():
    field = GustWind(10.0, 2.0)
    with pytest.raises(WindSpecError, match="shape"):
        field.velocity_at(0.0, np.zeros((3, 2)))
    with pytest.raises(WindSpecError, match="finite"):
        field.velocity_at(0.0, [[0.0, np.nan, 1.0]])
    with pytest.raises(WindSpecError, match="one time per point"):
        field.velocity_along(np.zeros(2), np.zeros((3, 3)))


def test_the_simulator_reads_the_wind_at_each_drag_body():
    """Moving the gantry 20 m upwind along a travelling gust gives the drag force the hook had at
    the start 2 s later; the two bodies of the rope at different heights see turbulence that
    differs."""
    crane = load("shipyard_gantry")
    dyn = CraneDynamics(crane)
    gust = parse_wind_spec("gust:10:+6:t0=5:rise=2")
    q, v = crane.q0.copy(), np.zeros(crane.nv)
    i = crane.joint_names.index("gantry_travel")
    moved = q.copy()
    moved[i] -= 20.0
    assert crane.hook_position(moved)[0] == pytest.approx(-20.0)
    np.testing.assert_allclose(dyn.drag_forces(moved, v, gust, 6.0),
                               dyn.drag_forces(q, v, gust, 8.0), rtol=1e-12)
    turbulence = TurbulentWind(12.0, 0.15, seed=2)
    f = dyn.drag_forces(q, v, turbulence, 100.0)
    w = dyn.wind_at_bodies(turbulence, 100.0, np.array([[0.0, 0.0, 37.5], [0.0, 0.0, 25.0]]))
    assert not np.allclose(w[0], w[1])
    assert np.all(np.sign(f[:, 0]) == 1.0)


def test_the_compiled_lookup_equals_the_numpy_path():
    """The C lookup (kernel.py) against the numpy arithmetic it replaces, on points in and out
    of the lattice's box, at the reference point, at negative and wrapped times, and as a term
    of a sum (advected with the sum's mean)."""
    field = TurbulentWind(11.0, 0.2, seed=12, direction_deg=75.0, duration=600.0)
    rng = np.random.default_rng(0)
    points = rng.uniform([-40.0, -40.0, 0.0], [40.0, 40.0, 50.0], size=(60, 3))
    points[7] = field.reference_point
    times = rng.uniform(-700.0, 1300.0, size=60)
    c = field.velocity_along(times, points)
    np.testing.assert_allclose(c, field._evaluate_numpy(times, points, True), rtol=0, atol=1e-10)
    assert np.array_equal(c[7], field.sample(times[7:8])[0])
    for t in (0.0, 17.35, 599.95):  # velocity_at: the simulator's call, a few bodies at once
        np.testing.assert_array_equal(field.velocity_at(t, points[:3]),
                                      field.velocity_along(np.full(3, t), points[:3]))
    gusty = field + GustWind(3.0, 5.0, t0=20.0, direction_deg=30.0)
    drift = gusty.mean_velocity()
    shifted = times - advection_lead(points, field.reference_point, drift)
    np.testing.assert_allclose(field.evaluate(times, points, drift),
                               field._evaluate_numpy(shifted, points, False), rtol=0, atol=1e-10)
    with pytest.raises(WindSpecError, match="finite"):
        field.velocity_at(np.nan, points[:2])


def test_a_copied_or_unpickled_field_looks_up_its_own_arrays(monkeypatch):
    """The compiled lookup reads arrays by address: a deep copy or an unpickled field (a dask
    worker's) must take its own, and without a compiler the numpy path gives the same wind."""
    field = TurbulentWind(12.0, 0.15, seed=1, duration=300.0)
    points = np.array([[3.0, 4.0, 20.0], [0.0, 0.0, 10.0]])
    expected = field.velocity_at(12.3, points)
    copies = [copy.deepcopy(field), pickle.loads(pickle.dumps(field))]
    del field
    far = [[30.0, -20.0, 5.0]]  # grows the copies' lattices (new store, new addresses)
    fresh = TurbulentWind(12.0, 0.15, seed=1, duration=300.0).velocity_at(40.0, far)
    for c in copies:
        np.testing.assert_array_equal(c.velocity_at(12.3, points), expected)
        np.testing.assert_array_equal(c.velocity_at(40.0, far), fresh)
    monkeypatch.setattr(kernel, "lattice_kernel", lambda: None)
    np.testing.assert_allclose(copies[0].velocity_at(12.3, points), expected, rtol=0, atol=1e-10)


def test_the_compiled_recursion_gives_the_numpy_nodes_bit_for_bit(monkeypatch):
    """The lattice's phasors (kernel.lattice_phasors: SplitMix64, the quadrant-reduced
    polynomials) and its recursion (kernel.lattice_mix, one pass) in C and in numpy round alike:
    the same nodes, bit for bit, on a box grown along, across and up the wind."""
    points = np.array([[-12.0, 7.0, 18.0], [14.0, -9.0, 31.0], [3.0, 22.0, 4.0]])
    if shutil.which("gcc") is not None:  # else both sides are numpy
        assert kernel.lattice_phasors() is not None and kernel.lattice_mix() is not None
    built = TurbulentWind(12.0, 0.15, seed=13, duration=120.0)
    built.velocity_at(1.0, points)
    monkeypatch.setattr(kernel, "lattice_mix", lambda: None)
    monkeypatch.setattr(kernel, "lattice_phasors", lambda: None)
    plain = TurbulentWind(12.0, 0.15, seed=13, duration=120.0)
    plain.velocity_at(1.0, points)
    assert built.lattice.nodes == plain.lattice.nodes and len(built.lattice) > 50
    assert np.array_equal(built.lattice.series, plain.lattice.series)


def test_the_phasors_are_uniform_unit_and_independent_across_nodes():
    """The phasors a node's key gives are on the unit circle to float rounding, their angles
    uniform (a Kolmogorov–Smirnov test at 1 %), and two neighbouring nodes' and two frequencies'
    of one node are uncorrelated: |mean(a b*)| < 3.5/√n, which an independent pair exceeds with
    probability exp(−3.5²) ≈ 5e-6."""
    from scipy import stats

    from crane_pin.wind.coherence import _phasors, node_key

    width = 20000
    keys = np.array([node_key(7, (0, 0, 1)), node_key(7, (0, 0, 2)), node_key(8, (0, 0, 1))],
                    dtype=np.uint64)
    z = np.empty((3, width), dtype=np.complex64)
    _phasors(keys, np.ones(width, dtype=np.float32), z)
    assert np.abs(np.abs(z) - 1.0).max() < 3e-7
    angle = (np.angle(z.astype(np.complex128)) / (2 * np.pi)) % 1.0
    for row in angle:
        assert stats.kstest(row, "uniform").pvalue > 0.01
    bound = 3.5 / np.sqrt(width)
    for a, b in ((z[0], z[1]), (z[0], z[2]), (z[0, :-1], z[0, 1:])):
        assert abs(np.mean(a * np.conj(b))) < bound


def test_moving_the_reference_point_drops_the_lattice_and_keeps_the_series_there():
    field = TurbulentWind(12.0, 0.15, seed=3, duration=600.0)
    field.velocity_at(10.0, [[20.0, 0.0, 10.0]])
    assert field.lattice is not None
    field.reference_point = [5.0, -3.0, 20.0]
    assert field.lattice is None
    t = np.array([1.0, 33.3])
    np.testing.assert_array_equal(field.velocity_along(t, np.tile([5.0, -3.0, 20.0], (2, 1))),
                                  field.sample(t))
    np.testing.assert_array_equal(field.reference_point, [5.0, -3.0, 20.0])


def test_a_run_whose_lattice_would_not_fit_is_refused_before_it_starts():
    """1 m spacing: the nodes along the shipyard gantry's 40 m of travel in a minute would take
    gigabytes; simulate refuses at once, naming the spec and the figure, and builds nothing."""
    crane = load("shipyard_gantry")
    spec = "kaimal:12:ti=0.15:seed=1:h=1"
    with pytest.raises(WindSpecError, match=r"kaimal:12:ti=0.15:seed=1:h=1.* \d+ MB > 1024 MB"):
        simulate(crane, None, spec, duration=60.0)
    field = parse_wind_spec(spec)
    with pytest.raises(WindSpecError, match="MB"):
        check_wind_memory(crane, field, crane.q0, 60.0, spec)
    assert field.lattice is None or len(field.lattice) == 0
    default = parse_wind_spec("kaimal:12:ti=0.15:seed=1:duration=600")
    size = check_wind_memory(crane, default, crane.q0, 60.0)
    # the estimate is the lattice of a transport along the gantry's reach: build that one
    path = reach_path(crane, crane.q0, 60.0, default.spacing)
    default.velocity_along(np.zeros(len(path)), path)
    assert size == pytest.approx(default.lattice.box_bytes(default.lattice._lo, default.lattice._hi,
                                                           len(default.lattice)), rel=1e-9)


def test_a_travelling_point_keeps_series_only_along_its_path():
    """A point travelling 250 m diagonally to the wind: the box of nodes from the reference point
    spans the whole rectangle, but only the nodes near the path keep a series (and only the box's
    faces their recursion stages), so memory follows the path; the values are those of a fresh
    field asked for one point alone."""
    field = TurbulentWind(12.0, 0.15, seed=4, duration=60.0)
    path = np.column_stack([np.linspace(0.0, 150.0, 31), np.linspace(0.0, 200.0, 31),
                            np.full(31, 10.0)])
    times = np.linspace(0.0, 50.0, 31)
    w = field.velocity_along(times, path)
    lattice = field.lattice
    volume = int(np.prod(lattice._hi - lattice._lo + 1))
    assert len(lattice) < 0.3 * volume
    # with the series store's spare room (it grows by doubling)
    assert lattice.nbytes < 0.5 * lattice.box_bytes(lattice._lo, lattice._hi, volume)
    fresh = TurbulentWind(12.0, 0.15, seed=4, duration=60.0)
    np.testing.assert_array_equal(fresh.velocity_along(times[15:16], path[15:16]), w[15:16])


def test_an_unhashable_spatial_field_still_runs():
    """The pre-run memory check caches its estimate per field; a field that cannot be a dict
    key (a user's dataclass, which has no hash) is estimated without the cache, not refused."""
    import dataclasses

    from crane_pin.wind.base import WindField

    @dataclasses.dataclass
    class Shear(WindField):
        k: float = 0.3

        def velocity(self, t, z=10.0):
            return np.array([self.k * float(z), 0.0])

    crane = load("shipyard_gantry")
    assert check_wind_memory(crane, Shear(), crane.q0, 0.2) == 0
    traj = simulate(crane, None, Shear(), duration=0.2)
    assert np.isfinite(traj.q).all()


_TIGHT = {"rtol": 1e-11, "atol": 1e-12}


def _hook_error(engine: str, direction: float, q0: dict) -> float:
    """Largest hook deviation [m] over 20 s of ``shipyard_gantry`` in spatial Kaimal wind at the
    default tolerances from the run at rtol 1e-11 (one field: its nodes are built once)."""
    crane = load("shipyard_gantry")
    field = TurbulentWind(12.0, 0.15, seed=1, direction_deg=direction)
    runs = [simulate(crane, None, field, duration=20.0, q0=q0, sample_dt=0.02, engine=engine,
                     **tol) for tol in ({}, _TIGHT)]
    assert runs[0].info["engine"] == engine
    return float(np.max(np.linalg.norm(runs[0].hook - runs[1].hook, axis=1)))


def test_default_tolerances_keep_the_hook_within_the_bar_in_spatial_turbulence():
    """Issue 13's bar (hook within 0.1 mm of a converged run over 20 s at the defaults) in
    spatial turbulence, on the Pinocchio path, which reads the wind at every stage's own body
    positions; the wind along the drifting trolley, swung in both planes. Measured 0.052 mm
    (0.0088 mm with the wind at 60 deg and one small swing; the piecewise-linear field gave
    0.32 / 0.52 mm, its kinks cost the step control 84 / 139 rejected steps)."""
    assert _hook_error("pinocchio", 90.0, {"rope_1_sway_x": 0.2, "rope_1_sway_y": -0.1}) < 1e-4


@pytest.mark.skipif(shutil.which("gcc") is None, reason="the compiled engine needs gcc")
@pytest.mark.parametrize("direction, q0", [
    (60.0, {"rope_1_sway_x": 0.05}),
    (90.0, {"rope_1_sway_x": 0.2, "rope_1_sway_y": -0.1}),
])
def test_compiled_engine_keeps_the_hook_within_the_bar_in_spatial_turbulence(direction, q0):
    """The same bar on the compiled engine, which reads a step's stage winds at positions
    extrapolated from its start to second order (p + c h dp/dt + (c h)^2/2 d2p/dt2, O(h^3) off).
    Measured 0.0097 mm with the wind at 60 deg and one small swing (0.66 mm with the
    piecewise-linear field); along the drifting trolley, swung in both planes, 0.043 mm (0.61 mm
    with the first-order extrapolation, on an earlier realisation; the Pinocchio path, at the
    stages' own positions, 0.052 mm)."""
    assert _hook_error("compiled", direction, q0) < 1e-4


def test_a_point_too_far_for_the_lattice_index_is_refused_by_name():
    """A finite coordinate beyond 1e12 m would overflow the C lookup's cell index: refused."""
    from crane_pin.wind.spec import parse_wind_spec

    field = parse_wind_spec("kaimal:12:ti=0.1:seed=1")
    assert np.all(np.isfinite(field.velocity_at(1.0, np.array([[1.0, 2.0, 10.0]]))))
    with pytest.raises(WindSpecError, match="below 1e12"):
        field.velocity_at(1.0, np.array([[1e13, 2.0, 10.0]]))


def test_copies_and_threads_do_not_share_the_lookup_or_the_lattice():
    """A shallow copy of a lattice is a whole copy (its node index and store grow in place), a
    copied field has its own lookup buffers, and threads sharing one field get what one thread
    gets: the lookup's buffers are per field and held under its lock."""
    import threading

    field = TurbulentWind(12.0, 0.15, seed=5, duration=120.0)
    points = np.array([[0.0, 0.0, 25.0], [3.0, -7.0, 30.0], [-12.0, 4.0, 18.0]])
    times = np.linspace(0.0, 60.0, 60)
    expected = np.array([field.velocity_at(float(t), points) for t in times])
    lattice = field.lattice
    twin = copy.copy(lattice)
    assert twin._index is not lattice._index and twin._store is not lattice._store
    nodes = len(lattice.nodes)
    twin.cell_rows(np.array([[40, 40, 4]]))  # grow the copy far away
    assert len(lattice.nodes) == nodes and len(twin.nodes) > nodes
    other = copy.copy(field)
    assert other._out is not field._out
    np.testing.assert_array_equal(other.velocity_at(7.5, points), field.velocity_at(7.5, points))
    got = [None] * 4

    def work(i: int) -> None:
        got[i] = np.array([field.velocity_at(float(t), points) for t in times])

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for g in got:
        np.testing.assert_array_equal(g, expected)
