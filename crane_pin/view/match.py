"""Which crane a trajectory file belongs to, and the check that its joints are that crane's."""

from __future__ import annotations

from pathlib import Path

from crane_pin.description.shipped import shipped_crane_names
from crane_pin.exceptions import TrajectoryError
from crane_pin.model import Crane, load
from crane_pin.simulation.trajectory import Trajectory


def check_joints(traj: Trajectory, crane: Crane, where: str = "trajectory") -> None:
    """Raise :class:`TrajectoryError` unless ``traj`` has exactly the crane's joints, in order."""
    if list(traj.joint_names) != crane.joint_names:
        missing = [j for j in crane.joint_names if j not in traj.joint_names]
        extra = [j for j in traj.joint_names if j not in crane.joint_names]
        detail = []
        if missing:
            detail.append(f"missing q_ columns for {missing}")
        if extra:
            detail.append(f"joints {extra} are not in the crane")
        if not detail:
            detail.append(f"joint order {traj.joint_names} differs from {crane.joint_names}")
        raise TrajectoryError(f"{where}: not a run of {crane.label}: {'; '.join(detail)}")


def crane_for(traj: Trajectory, crane: str | Path | Crane | None = None) -> Crane:
    """The crane to draw ``traj`` with.

    Parameters
    ----------
    traj : Trajectory
    crane : str, Path, Crane or None
        A loaded crane, a shipped crane name or a URDF path. When omitted: the name recorded in
        ``traj.info["crane"]`` (``.npz`` runs) if it is a shipped crane, else the one shipped
        crane whose joint names equal the trajectory's.

    Raises
    ------
    TrajectoryError
        The joints do not match, or no (or more than one) shipped crane matches.
    """
    where = traj.info.get("source", "trajectory")
    if isinstance(crane, Crane):
        chosen = crane
    elif crane is not None:
        chosen = load(crane)
    elif traj.info.get("crane") in shipped_crane_names():
        chosen = load(traj.info["crane"])
    else:
        matches = [c for c in (load(n) for n in shipped_crane_names())
                   if c.joint_names == list(traj.joint_names)]
        if len(matches) != 1:
            found = "no" if not matches else f"{len(matches)} ({[c.name for c in matches]})"
            raise TrajectoryError(f"{where}: {found} shipped crane has joints "
                                  f"{traj.joint_names}; pass the crane (a shipped name or a "
                                  "URDF path) explicitly")
        chosen = matches[0]
    check_joints(traj, chosen, where)
    return chosen
