"""Cross-check against an independent engine: MuJoCo, built from the same URDF numbers.

The MJCF is written here from the ``pin.Model`` the URDF loads to: one body per rigid link (a run
of joints joined by massless frames at the same origin, such as a rope link's two sway joints
or the six joints a multi-rope block floats on, is one body with several joints, which MuJoCo
composes in order), hinge and slide joints on the same axes, the same masses, centres of mass and
inertia tensors, joint damping. What MuJoCo lacks is added in its passive-force callback, a C
function (:data:`PASSIVE_SOURCE`, compiled through the project's gcc cache and installed by
``ctypes``, so MuJoCo calls it at every stage of its RK4 integrator with no Python in the loop):
the smoothed Coulomb friction ``c tanh(v / v_s)`` and the air drag of every drag body,
``F = ½ ρ C_D A |w − v| (w − v)`` at the body's drag point (a MuJoCo site) in a constant wind
``w``, applied there by ``mj_applyFT`` (docs/physics.md §2; MuJoCo's own fluid model is a
per-axis law, not this one). A multi-rope block's loop closures are MuJoCo ``connect``
equality constraints between sites at the two closure points, made stiff (time constant 2 ms,
impedance 0.9999) so their compliance is far below the bar.

MuJoCo runs RK4 at 1 ms; the project's simulator runs at its default settings (air density,
tolerances, engine). The bar: the hook within 0.1 mm over 20 s of free swing in a 10 m/s wind.
"""

from __future__ import annotations

import ctypes
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from crane_pin.dynamics.constrained import dynamics_for
from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.simulation.simulate import initial_state
from crane_pin.symbolic.codegen import compile_source
from crane_pin.wind.constant import ConstantWind

mujoco = pytest.importorskip("mujoco")
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="the passive callback is compiled by gcc")

MJ_STEP = 1e-3  # [s]
DURATION = 20.0  # [s]
HOOK_BAR = 1e-4  # [m]
WIND = ConstantWind(10.0, 30.0)  # 10 m/s from 30°, the same at every height

#: MuJoCo's passive-force callback: the project's friction and drag laws (module docstring).
PASSIVE_SOURCE = r"""
#include <math.h>
#include <mujoco/mujoco.h>
#define CP_MAX 64
static int n_sites, n_dofs, sites[CP_MAX], dofs[CP_MAX];
static double cdas[CP_MAX], coulombs[CP_MAX], rho, wind_x, wind_y, v_s;

int crosscheck_setup(int ns, const int* s, const double* cda, int nd, const int* d,
                     const double* coulomb, double rho_, double wx, double wy, double vs) {
  int i;
  if (ns > CP_MAX || nd > CP_MAX) return 1;
  n_sites = ns; n_dofs = nd; rho = rho_; wind_x = wx; wind_y = wy; v_s = vs;
  for (i = 0; i < ns; ++i) { sites[i] = s[i]; cdas[i] = cda[i]; }
  for (i = 0; i < nd; ++i) { dofs[i] = d[i]; coulombs[i] = coulomb[i]; }
  return 0;
}

void crosscheck_passive(const mjModel* m, mjData* d) {
  int i;
  const mjtNum zero[3] = {0, 0, 0};
  for (i = 0; i < n_dofs; ++i)
    d->qfrc_passive[dofs[i]] -= coulombs[i] * tanh(d->qvel[dofs[i]] / v_s);
  for (i = 0; i < n_sites; ++i) {
    mjtNum vel[6], rel[3], force[3], speed;
    int k;
    mj_objectVelocity(m, d, mjOBJ_SITE, sites[i], vel, 0);  /* world axes: [rot; lin] */
    rel[0] = wind_x - vel[3]; rel[1] = wind_y - vel[4]; rel[2] = -vel[5];
    speed = sqrt(rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2]);
    for (k = 0; k < 3; ++k) force[k] = 0.5 * rho * cdas[i] * speed * rel[k];
    mj_applyFT(m, d, force, zero, d->site_xpos + 3 * sites[i], m->site_bodyid[sites[i]],
               d->qfrc_passive);
  }
}
"""


def _passive_library() -> ctypes.CDLL:
    """The compiled callback, its MuJoCo symbols resolved against the library the bindings
    loaded (made global first, so no link step is needed)."""
    package = Path(mujoco.__file__).parent
    ctypes.CDLL(str(next(package.glob("libmujoco.so*"))), mode=ctypes.RTLD_GLOBAL)
    lib = ctypes.CDLL(str(compile_source("crosscheck_passive", PASSIVE_SOURCE, flags=(
        "-O2", "-fPIC", "-shared", f"-I{package / 'include'}"))))
    ints, reals = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)
    lib.crosscheck_setup.argtypes = [ctypes.c_int, ints, reals, ctypes.c_int, ints, reals,
                                     ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                     ctypes.c_double]
    lib.crosscheck_setup.restype = ctypes.c_int
    return lib

_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def _joint_axis(jmodel) -> tuple[str, np.ndarray]:
    """``("hinge" | "slide", axis)`` of a 1-DoF Pinocchio joint."""
    name = jmodel.shortname()
    kind = "hinge" if "Revolute" in name or name.startswith("JointModelR") else "slide"
    if "Unaligned" in name:
        return kind, np.asarray(jmodel.extract().axis, dtype=float)
    return kind, np.array(_AXES[name[-1]])


def _numbers(v) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.ravel(v))


def mjcf_from_model(crane) -> tuple[str, dict[int, str]]:
    """MJCF text of ``crane`` and the MuJoCo body of each Pinocchio joint's frame (the body a
    point fixed in that joint's frame rides on)."""
    model = crane.model
    children: dict[int, list[int]] = {}
    for i in range(1, model.njoints):
        children.setdefault(model.parents[i], []).append(i)

    def merged_into_parent(i: int) -> bool:
        # a joint whose parent frame is massless, at the same origin and alone: one more
        # joint of the same body
        p = model.parents[i]
        place = model.jointPlacements[i]
        return (p > 0 and model.inertias[p].mass == 0.0 and len(children.get(p, [])) == 1
                and np.allclose(place.translation, 0) and np.allclose(place.rotation, np.eye(3)))

    body_of: dict[int, str] = {}

    def body(i: int) -> str:
        group = [i]
        while len(children.get(group[-1], [])) == 1 and merged_into_parent(
                children[group[-1]][0]):
            group.append(children[group[-1]][0])
        name = f"b_{model.names[group[-1]]}"
        for j in group:
            body_of[j] = name
        last = group[-1]
        place = model.jointPlacements[i]
        quat = pin.Quaternion(place.rotation)
        joints = []
        for j in group:
            kind, axis = _joint_axis(model.joints[j])
            iv = model.joints[j].idx_v
            joints.append(f'<joint name="{model.names[j]}" type="{kind}" axis="{_numbers(axis)}" '
                          f'damping="{float(model.damping[iv]):.17g}" limited="false"/>')
        inertia = model.inertias[last]
        inertial = ""
        if inertia.mass > 0:
            tensor = inertia.inertia  # about the centre of mass, in the body's axes
            full = [tensor[0, 0], tensor[1, 1], tensor[2, 2], tensor[0, 1], tensor[0, 2],
                    tensor[1, 2]]
            inertial = (f'<inertial pos="{_numbers(inertia.lever)}" mass="{inertia.mass:.17g}" '
                        f'fullinertia="{_numbers(full)}"/>')
        site_xml = "".join(f'<site name="{name}_{s}" pos="{_numbers(point)}"/>'
                           for s, (_, point) in enumerate(_points_on(crane, last)))
        inner = "".join(body(c) for c in children.get(last, []))
        return (f'<body name="{name}" pos="{_numbers(place.translation)}" '
                f'quat="{quat.w:.17g} {quat.x:.17g} {quat.y:.17g} {quat.z:.17g}">'
                f'{"".join(joints)}{inertial}{site_xml}{inner}</body>')

    tree = "".join(body(c) for c in children.get(0, []))
    equality = "".join(
        f'<connect site1="{_site(crane, body_of, c.parent_joint, c.parent_point)}" '
        f'site2="{_site(crane, body_of, c.child_joint, c.child_point)}" '
        f'solref="0.002 1" solimp="0.9999 0.9999 0.001"/>' for c in crane.closures)
    xml = (f'<mujoco model="{crane.name}"><compiler angle="radian" autolimits="false"/>'
           f'<option timestep="{MJ_STEP}" integrator="RK4" '
           f'gravity="{_numbers(model.gravity.linear)}"/>'
           f'<worldbody>{tree}</worldbody><equality>{equality}</equality></mujoco>')
    return xml, body_of


def _points_on(crane, joint: int) -> list[tuple[int, np.ndarray]]:
    """Every point the cross-check needs in a joint's frame: the hook, the closure points and
    the drag points."""
    pts = [(crane.hook_joint, crane.hook_point)]
    for c in crane.closures:
        pts += [(c.parent_joint, c.parent_point), (c.child_joint, c.child_point)]
    pts += [(b.joint, b.point) for b in crane.drag_bodies]
    return [(j, np.asarray(p, float)) for j, p in pts if j == joint]


def _site(crane, body_of: dict[int, str], joint: int, point: np.ndarray) -> str:
    for s, (_, p) in enumerate(_points_on(crane, joint)):
        if np.allclose(p, point):
            return f"{body_of[joint]}_{s}"
    raise AssertionError(f"no site at {point} on joint {joint}")


class MujocoCrane:
    """A crane in MuJoCo with the project's friction and air drag in a constant wind in the
    passive callback (:data:`PASSIVE_SOURCE`)."""

    def __init__(self, crane, wind: ConstantWind = WIND, rho: float | None = None) -> None:
        self.crane = crane
        xml, self.body_of = mjcf_from_model(crane)
        self.m = mujoco.MjModel.from_xml_string(xml)
        self.d = mujoco.MjData(self.m)
        model = crane.model
        names = [model.names[j] for j in range(1, model.njoints)]
        self.qadr = np.array([self.m.joint(n).qposadr[0] for n in names])
        vadr = np.array([self.m.joint(n).dofadr[0] for n in names], dtype=np.intc)
        coulomb = np.asarray(model.friction, float)
        dyn = dynamics_for(crane)  # the simulator's default physics constants
        rho = dyn.drag.rho if rho is None else rho
        site_ids = np.array([mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_SITE,
                                               _site(crane, self.body_of, b.joint, b.point))
                             for b in crane.drag_bodies], dtype=np.intc)
        cda = np.array([b.cda for b in crane.drag_bodies], dtype=float)
        wx, wy = (float(c) for c in wind.velocity(0.0, 0.0))
        self.lib = _passive_library()
        ints, reals = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)
        # the callback copies the arrays, which need not outlive the call
        assert self.lib.crosscheck_setup(
            len(site_ids), site_ids.ctypes.data_as(ints), cda.ctypes.data_as(reals), len(vadr),
            vadr.ctypes.data_as(ints), coulomb.ctypes.data_as(reals), rho, wx, wy,
            dyn.friction.coulomb_velocity) == 0
        self.hook_site = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_SITE,
                                           _site(crane, self.body_of, crane.hook_joint,
                                                 crane.hook_point))

    def hook_path(self, q0: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Hook positions [m] at ``times`` [s] (multiples of the MuJoCo step) of a free swing."""
        self.d.qpos[self.qadr] = q0
        self.d.qvel[:] = 0.0
        mujoco.mj_forward(self.m, self.d)
        steps = np.rint(np.asarray(times) / MJ_STEP).astype(int)
        out = np.empty((len(times), 3))
        mujoco.set_mjcb_passive(self.lib.crosscheck_passive)
        try:
            done = 0
            for k, n in enumerate(steps):
                if n > done:
                    mujoco.mj_step(self.m, self.d, n - done)
                    done = n
                mujoco.mj_forward(self.m, self.d)
                out[k] = self.d.site_xpos[self.hook_site]
        finally:
            mujoco.set_mjcb_passive(None)
        return out


def _crosscheck(crane, q0: dict[str, float]) -> tuple[float, float]:
    """Largest hook distance [m] between the engines over the run, and the largest hook
    displacement [m] the drag makes in MuJoCo (how much the check is about drag)."""
    q, v = initial_state(crane, q0, None)
    traj = simulate(crane, wind=WIND, duration=DURATION, q0=q, sample_dt=0.5)
    engine = MujocoCrane(crane)
    other = engine.hook_path(q, traj.t)
    assert np.allclose(other[0], traj.hook[0], atol=1e-9)  # the same crane at the start
    still = MujocoCrane(crane, rho=0.0).hook_path(q, traj.t)
    return (float(np.max(np.linalg.norm(other - traj.hook, axis=1))),
            float(np.max(np.linalg.norm(still - other, axis=1))))


def test_mjcf_has_the_urdf_masses():
    crane = load("shipyard_gantry_chain")
    engine = MujocoCrane(crane)
    total = sum(crane.model.inertias[i].mass for i in range(1, crane.model.njoints))
    assert engine.m.body_mass.sum() == pytest.approx(total, rel=1e-12)
    assert engine.m.nv == crane.nv


def test_free_swing_of_the_eight_link_chain_matches_mujoco():
    """Every link its own angle (all modes swing), the gantry and trolley free, in a 10 m/s
    wind. Measured: 2.0e-5 mm (the drag moves the hook by 3.5 m)."""
    crane = load("shipyard_gantry_chain")
    rng = np.random.default_rng(7)
    q0 = {crane.joint_names[crane.q_index(j)]: float(rng.uniform(-0.05, 0.05))
          for j in crane.roles.rope_joints}
    err, drag = _crosscheck(crane, q0)
    assert err < HOOK_BAR, f"hook {err * 1e3:.3g} mm off MuJoCo"
    assert drag > 1000 * HOOK_BAR  # the drag matters: a missing or wrong law would show


def test_free_swing_of_the_two_rope_block_matches_mujoco():
    """The block displaced along and across the rails, its two ropes closed by MuJoCo connect
    constraints; the start is put on the loops first; a 10 m/s wind. Measured: 3.5e-5 mm (the
    drag moves the hook by 3.2 m)."""
    crane = load("shipyard_gantry_2rope")
    err, drag = _crosscheck(crane, {"block_x": 0.3, "block_y": -0.2})
    assert err < HOOK_BAR, f"hook {err * 1e3:.3g} mm off MuJoCo"
    assert drag > 1000 * HOOK_BAR  # the drag matters: a missing or wrong law would show
