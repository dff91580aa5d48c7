"""The :class:`Trajectory`: everything one simulation produced, its metrics, CSV and ``.npz``.

CSV layout (one header row, SI units): ``t``, ``hook_x``, ``hook_y``, ``hook_z`` [m],
``sway_x``, ``sway_y`` [rad], ``energy`` [J], ``wind_x``, ``wind_y`` [m/s] (at the hook),
then ``q_<joint>`` [m or rad] and ``v_<joint>`` [m/s or rad/s] per joint and ``u_<role>`` [N]
per actuator; a run with a state estimator adds its estimates beside them as ``est_q_<joint>``,
``est_v_<joint>``, ``est_wind_x``, ``est_wind_y``, ``est_wind_force_x``/``_y`` [N] and
``est_sway_bias_x``/``_y`` [rad] (:class:`mpc.crane.estimator.EstimatingController`); a run with
braked or driven carriages adds ``carriage_force_<role>`` [N], the brake, drive and buffer force
on each travel axis.
"""

from __future__ import annotations

import csv
import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from crane_pin.exceptions import TrajectoryError
from crane_pin.io import atomic_path, atomic_write

_FIXED = ["t", "hook_x", "hook_y", "hook_z", "sway_x", "sway_y", "energy", "wind_x", "wind_y"]


@dataclass
class Trajectory:
    """A simulated (or recorded) crane run.

    Attributes
    ----------
    t : (n,) array [s]
    q, v : (n, nq), (n, nv) arrays — joint positions [m, rad] and velocities [m/s, rad/s]
    u : (n, nu) array — motor forces applied over the step that starts at ``t`` [N]
    wind : (n, 2) array — horizontal wind at the hook [m/s]
    hook : (n, 3) array — hook centre of mass, world frame [m]
    sway : (n, 2) array — rope angles from vertical in the x–z and y–z planes [rad]
    energy : (n,) array — kinetic plus potential energy [J]
    joint_names, actuators : list of str
    info : dict — crane name, time step, wind and controller description, controller statistics
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    wind: np.ndarray
    hook: np.ndarray
    sway: np.ndarray
    energy: np.ndarray
    joint_names: list[str]
    actuators: list[str]
    info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def joint(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity series of one joint."""
        if name not in self.joint_names:
            raise TrajectoryError(f"no joint '{name}' in this trajectory "
                                  f"({', '.join(self.joint_names)})")
        i = self.joint_names.index(name)
        return self.q[:, i], self.v[:, i]

    # -- metrics ---------------------------------------------------------------------------------
    def _window(self, after: float) -> np.ndarray:
        mask = self.t >= after
        if not mask.any():
            raise TrajectoryError(f"no samples after t = {after} s (run ends at {self.t[-1]} s)")
        return mask

    def sway_peak(self, after: float = 0.0) -> float:
        """Largest rope angle from vertical, ``max √(sway_x² + sway_y²)`` [rad]."""
        s = self.sway[self._window(after)]
        return float(np.max(np.hypot(s[:, 0], s[:, 1])))

    def sway_rms(self, after: float = 0.0) -> float:
        """RMS rope angle from vertical [rad]."""
        s = self.sway[self._window(after)]
        return float(np.sqrt(np.mean(s[:, 0] ** 2 + s[:, 1] ** 2)))

    def residual_sway(self, after: float, reference: np.ndarray | None = None) -> float:
        """Oscillation amplitude after ``after`` [s] about a reference angle [rad].

        ``reference`` is the quasi-static angle series ``(n, 2)`` (e.g. the drag equilibrium in
        the wind that blew); by default the window's mean angle. The amplitude is the largest
        deviation ``max |θ − θ_ref|`` over the window, both planes combined.
        """
        mask = self._window(after)
        s = self.sway[mask]
        ref = s.mean(axis=0) if reference is None else np.asarray(reference)[mask]
        d = s - ref
        return float(np.max(np.hypot(d[:, 0], d[:, 1])))

    def settling_time(self, tolerance: float, reference: np.ndarray | None = None) -> float:
        """First time after which the sway stays within ``tolerance`` [rad] of the reference
        (default: the final 10 % of the run's mean angle); ``inf`` if it never settles."""
        if reference is None:
            tail = self.sway[self.t >= self.t[0] + 0.9 * self.duration]
            reference = np.broadcast_to(tail.mean(axis=0), self.sway.shape)
        d = self.sway - np.asarray(reference)
        outside = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) > tolerance)
        if len(outside) == 0:
            return float(self.t[0])
        if outside[-1] == len(self.t) - 1:
            return math.inf
        return float(self.t[outside[-1] + 1])

    def metrics(self, after: float = 0.0,
                equilibrium: np.ndarray | None = None) -> dict[str, float]:
        """Sway figures of the run, as a dict; every name says what it measures.

        Parameters
        ----------
        after : float
            Start [s] of the window of the residual sway.
        equilibrium : (n, 2) array, optional
            Quasi-static (drag equilibrium) angles [rad] per sample, e.g.
            :func:`crane_pin.simulation.metrics.quasi_static_angles`; adds the sway about it.

        Returns
        -------
        dict
            ``sway_angle_peak_rad``, ``sway_angle_rms_rad``: the raw rope angle from vertical
            [rad] over the run; ``residual_sway_about_mean_rad``: max |θ − mean θ| after
            ``after``; ``duration_s``. With ``equilibrium``: ``sway_about_equilibrium_peak_rad``,
            ``sway_about_equilibrium_rms_rad`` (|θ − θ_qs| over the run) and
            ``residual_sway_about_equilibrium_rad`` (max after ``after``). The older keys stay:
            ``sway_peak_rad``, ``sway_rms_rad`` are the raw angle (= ``sway_angle_*``) and
            ``residual_sway_rad`` is ``residual_sway_about_mean_rad`` here (in
            :func:`~crane_pin.simulation.metrics.closed_loop_stats` these three old keys are the
            sway about the equilibrium).
        """
        peak, rms, resid = self.sway_peak(), self.sway_rms(), self.residual_sway(after)
        out = {
            "sway_angle_peak_rad": peak,
            "sway_angle_rms_rad": rms,
            "residual_sway_about_mean_rad": resid,
            "sway_peak_rad": peak,
            "sway_rms_rad": rms,
            "residual_sway_rad": resid,
            "duration_s": self.duration,
        }
        if equilibrium is not None:
            ref = np.asarray(equilibrium, dtype=float)
            if ref.shape != self.sway.shape:
                raise TrajectoryError(f"equilibrium angles have shape {ref.shape}, the sway "
                                      f"{self.sway.shape}")
            dev = np.hypot(*(self.sway - ref).T)
            out.update(sway_about_equilibrium_peak_rad=float(dev.max()),
                       sway_about_equilibrium_rms_rad=float(np.sqrt(np.mean(dev ** 2))),
                       residual_sway_about_equilibrium_rad=self.residual_sway(after, ref))
        return out

    # -- CSV / npz -------------------------------------------------------------------------------
    @property
    def columns(self) -> list[str]:
        return (_FIXED + [f"q_{j}" for j in self.joint_names]
                + [f"v_{j}" for j in self.joint_names] + [f"u_{a}" for a in self.actuators]
                + self._estimates()[0] + self._carriage_forces()[0])

    def _carriage_forces(self) -> tuple[list[str], np.ndarray]:
        """``carriage_force_<role>`` [N] columns: the force braked or driven carriages felt
        from their brakes, drives and buffers (``info["carriage_force"]``: ``roles``,
        ``values`` per row; :mod:`crane_pin.dynamics.carriages`)."""
        rec = self.info.get("carriage_force")
        if not rec or len(rec.get("values", ())) != len(self.t):
            return [], np.zeros((len(self.t), 0))
        return ([f"carriage_force_{r}" for r in rec["roles"]],
                np.asarray(rec["values"], dtype=float).reshape(len(self.t), -1))

    def _estimates(self) -> tuple[list[str], np.ndarray]:
        """``est_<name>`` columns from a state estimator's log (``info["estimate"]`` or the
        controller's ``info["controller_stats"]["estimate"]``: ``t``, ``columns``, ``values``),
        each estimate held from its sample time to the next (what the controller used)."""
        est = self.info.get("estimate") or (self.info.get("controller_stats") or {}).get(
            "estimate")
        if not est or not est.get("t"):
            return [], np.zeros((len(self.t), 0))
        t_est = np.asarray(est["t"], dtype=float)
        idx = np.clip(np.searchsorted(t_est, self.t + 1e-9, side="right") - 1, 0, len(t_est) - 1)
        return [f"est_{c}" for c in est["columns"]], np.asarray(est["values"], dtype=float)[idx]

    def table(self) -> np.ndarray:
        """All CSV columns as one ``(n, ncols)`` array."""
        return np.column_stack([self.t, self.hook, self.sway, self.energy, self.wind, self.q,
                                self.v, self.u, self._estimates()[1],
                                self._carriage_forces()[1]])

    def to_csv(self, path: str | Path) -> Path:
        path = Path(path)
        with atomic_write(path, newline="") as fh:  # a cut run leaves no truncated file
            writer = csv.writer(fh)
            writer.writerow(self.columns)
            writer.writerows(self.table().tolist())
        return path

    def to_npz(self, path: str | Path) -> Path:
        path = Path(path)
        with atomic_path(path) as tmp:
            self._savez(tmp)
        return path

    def _savez(self, path: Path) -> None:
        np.savez_compressed(path, t=self.t, q=self.q, v=self.v, u=self.u, wind=self.wind,
                            hook=self.hook, sway=self.sway, energy=self.energy,
                            joint_names=np.array(self.joint_names),
                            actuators=np.array(self.actuators),
                            info=np.array(json.dumps(self.info, default=str)))

    def save(self, path: str | Path) -> Path:
        """Save as CSV or ``.npz`` by the file's suffix."""
        path = Path(path)
        if path.suffix == ".npz":
            return self.to_npz(path)
        if path.suffix == ".csv":
            return self.to_csv(path)
        raise TrajectoryError(f"{path}: unknown trajectory format '{path.suffix}' "
                              "(use .csv or .npz)")

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a trajectory written by :meth:`save` (CSV or ``.npz``)."""
        path = Path(path)
        if not path.is_file():
            raise TrajectoryError(f"{path}: no such trajectory file")
        if path.suffix == ".npz":
            return cls._from_npz(path)
        try:
            return cls._from_csv(path)
        except (UnicodeDecodeError, csv.Error) as exc:  # not text, or NUL bytes
            raise TrajectoryError(f"{path}: not a crane-pin trajectory CSV ("
                                  f"{type(exc).__name__}: {str(exc)[:80]})") from None

    @classmethod
    def _from_npz(cls, path: Path) -> Trajectory:
        try:
            with np.load(path, allow_pickle=False) as z:
                return cls(t=z["t"], q=z["q"], v=z["v"], u=z["u"], wind=z["wind"],
                           hook=z["hook"], sway=z["sway"], energy=z["energy"],
                           joint_names=[str(s) for s in z["joint_names"]],
                           actuators=[str(s) for s in z["actuators"]],
                           info=json.loads(str(z["info"])))
        except (KeyError, ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
            # a truncated .npz is a broken zip archive
            raise TrajectoryError(f"{path}: not a crane-pin trajectory, or truncated "
                                  f"({type(exc).__name__}: {exc})") from None

    @classmethod
    def _from_csv(cls, path: Path) -> Trajectory:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            try:
                header = next(reader)
            except StopIteration:
                raise TrajectoryError(f"{path}: empty file") from None
            missing = [c for c in _FIXED if c not in header]
            if missing:
                raise TrajectoryError(f"{path}: missing column(s) {missing}")
            rows = []
            for lineno, row in enumerate(reader, start=2):
                try:
                    values = [float(x) for x in row]
                except ValueError:
                    raise TrajectoryError(f"{path}: line {lineno}: non-numeric value") from None
                if len(values) != len(header):
                    raise TrajectoryError(f"{path}: line {lineno}: {len(values)} values, header "
                                          f"has {len(header)}")
                rows.append(values)
        if not rows:
            raise TrajectoryError(f"{path}: no data rows")
        data = np.array(rows)
        if not np.all(np.isfinite(data)):
            bad = int(np.argwhere(~np.isfinite(data))[0, 0]) + 2
            raise TrajectoryError(f"{path}: line {bad}: non-finite value")
        col = {name: data[:, i] for i, name in enumerate(header)}
        joints = [c[2:] for c in header if c.startswith("q_")]
        actuators = [c[2:] for c in header if c.startswith("u_")]
        missing_v = [j for j in joints if f"v_{j}" not in col]
        if missing_v:
            raise TrajectoryError(f"{path}: missing velocity column(s) "
                                  f"{['v_' + j for j in missing_v]}")

        def stack(names: list[str]) -> np.ndarray:
            return np.column_stack([col[n] for n in names]) if names else np.zeros((len(data), 0))

        return cls(t=col["t"], q=stack([f"q_{j}" for j in joints]),
                   v=stack([f"v_{j}" for j in joints]), u=stack([f"u_{a}" for a in actuators]),
                   wind=stack(["wind_x", "wind_y"]), hook=stack(["hook_x", "hook_y", "hook_z"]),
                   sway=stack(["sway_x", "sway_y"]), energy=col["energy"], joint_names=joints,
                   actuators=actuators, info={"source": str(path)})

    def __repr__(self) -> str:
        return (f"Trajectory(n={len(self)}, t=[{self.t[0]:.3g}, {self.t[-1]:.3g}] s, "
                f"joints={len(self.joint_names)}, actuators={self.actuators}, "
                f"peak_sway={self.sway_peak():.4g} rad)")
