"""A multi-rope block with foreign names: the shipped 2-rope block with every joint and link
renamed (``Jnt03``, ``Lnk07``, ... in document order, so no shipped name or prefix is left) and
the robot too (``CadBlock``), loaded with the role map :func:`crane_pin.model.load` takes
(tests/test_foreign_crane.py does the same for the single-rope crane). Its dynamics, drag
equilibrium and reduced MPC model must be the shipped block's.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from crane_pin.analysis.equilibrium import equilibrium
from crane_pin.description import shipped_spec, to_urdf
from crane_pin.model import load
from mpc.crane.model import PendulumParameters, multirope_compliance

NAME = "shipyard_gantry_2rope"


@pytest.fixture(scope="module")
def cranes(tmp_path_factory):
    """``(shipped, foreign, {shipped joint: foreign joint})``."""
    text = to_urdf(shipped_spec(NAME))
    root = ET.fromstring(text)
    joints = [j.get("name") for j in root.iter("joint")]
    links = [k.get("name") for k in root.iter("link") if k.get("name") != "world"]
    rename = {old: f"Jnt{k:02d}" for k, old in enumerate(joints)}
    rename |= {old: f"Lnk{k:02d}" for k, old in enumerate(links)}
    rename[root.get("name")] = "CadBlock"  # the robot too: no lookup by the shipped name
    # every quoted name: joint and link names, their parent/child references and those of the
    # loop closures and the suspension point (materials keep theirs)
    foreign = re.sub(r'"([A-Za-z0-9_]+)"', lambda m: f'"{rename.get(m[1], m[1])}"', text)
    assert not set(re.findall(r'"([a-z][a-z0-9_]*)"', foreign)) & set(rename)
    path = tmp_path_factory.mktemp("foreign") / "block.urdf"
    path.write_text(foreign)
    roles = {"gantry": rename["gantry_travel"], "trolley": rename["trolley_travel"],
             "hook": rename["hook"]}
    return load(NAME), load(path, roles=roles), {j: rename[j] for j in joints}


def _to_foreign(shipped, foreign, names, x: np.ndarray) -> np.ndarray:
    """A per-joint vector of the shipped block in the foreign block's joint order."""
    out = np.full(foreign.nv, np.nan)  # a joint left out fails the comparison
    for old, new in names.items():
        if old in shipped.joint_names:
            out[foreign.v_index(new)] = x[shipped.v_index(old)]
    return out


def test_same_dynamics(cranes):
    """``pin.aba`` at a random state with random joint forces equal to 1e-12, and the rope loops
    closed by the same constraints."""
    shipped, foreign, names = cranes
    assert (foreign.nq, foreign.nv, len(foreign.closures)) == (shipped.nq, shipped.nv, 2)
    rng = np.random.default_rng(3)
    q, v, tau = (rng.uniform(-0.3, 0.3, shipped.nv) for _ in range(3))
    a = pin.aba(shipped.model, shipped.model.createData(), q, v, tau * 1e4)
    a_foreign = pin.aba(foreign.model, foreign.model.createData(),
                        *(_to_foreign(shipped, foreign, names, x) for x in (q, v, tau * 1e4)))
    np.testing.assert_allclose(a_foreign, _to_foreign(shipped, foreign, names, a), rtol=1e-12,
                               atol=1e-12)


def test_same_equilibrium_in_wind(cranes):
    """The 12 m/s drag equilibrium (oblique, so the block twists): same state, forces, hook."""
    shipped, foreign, names = cranes
    wind = (12.0 * np.cos(0.5), 12.0 * np.sin(0.5))
    ours, theirs = equilibrium(foreign, wind), equilibrium(shipped, wind)
    assert foreign.actuators == shipped.actuators
    np.testing.assert_allclose(ours.q, _to_foreign(shipped, foreign, names, theirs.q),
                               atol=1e-10)
    np.testing.assert_allclose(ours.u, theirs.u, rtol=1e-9)
    np.testing.assert_allclose(ours.hook, theirs.hook, atol=1e-10)
    assert abs(foreign.hook_twist(ours.q)) > 0.01


def test_same_reduced_mpc_model(cranes):
    """The reduced model's parameters and the compliance they come from are the shipped ones
    (to 1e-8: the sway modes are eigenvalues in another joint order, and ``pivot_drop`` is the
    difference ``hook_length − l_eq`` of two ~25 m lengths, 2e-9 relative apart)."""
    shipped, foreign, _ = cranes
    ours, theirs = multirope_compliance(foreign), multirope_compliance(shipped)
    for field in ("hook", "twist", "matrix"):
        np.testing.assert_allclose(getattr(ours, field), getattr(theirs, field), rtol=1e-9,
                                   atol=1e-15, err_msg=field)
    mine, ref = PendulumParameters.from_crane(foreign), PendulumParameters.from_crane(shipped)
    for field, value in vars(ref).items():
        if field == "caveats":
            assert mine.caveats == value == ()
        elif value is not None:
            np.testing.assert_allclose(getattr(mine, field), value, rtol=1e-8, err_msg=field)
        else:
            assert getattr(mine, field) is None, field
