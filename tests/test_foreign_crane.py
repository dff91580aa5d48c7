"""Every command that takes a crane, on a CAD-exported URDF with foreign names and STL meshes:
simulate (open loop, under a controller, braked), analyze, urdf, view, identify, study models
and sweep (a sweep file with ``role.*`` and ``package_dir``).

The URDF (tests/cad_crane.py) is ``shipyard_gantry`` renamed (``Joint_RailTravel``,
``Block_LINK``, ...), its hook block an upper-case ``.STL`` behind a ``package://`` URI and its
trolley a relative ``../meshes/crab.Stl``. Each command gets ``--role`` and ``--package-dir``;
its numbers must equal the shipped crane's.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import umsgpack
from cad_crane import JOINTS, ROLES, write_cad_crane
from meshcat import Visualizer
from typer.testing import CliRunner

import crane_pin.cli  # noqa: F401  (registers every command)
from crane_pin.cli.app import app
from crane_pin.exceptions import DescriptionError
from crane_pin.model import load
from crane_pin.simulation import simulate
from crane_pin.view.replay_html import RecordingWindow
from crane_pin.view.scene import CraneScene

runner = CliRunner()


@pytest.fixture(scope="module")
def cad(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cad")
    urdf = write_cad_crane(folder)
    options = [a for role, name in ROLES.items() for a in ("--role", f"{role}={name}")]
    return urdf, options + ["--package-dir", str(folder)], folder


def _ok(args):
    result = runner.invoke(app, [str(a) for a in args])
    assert result.exit_code == 0, result.output
    return result.output


def test_meshes_resolve_by_package_and_relative_path(cad):
    urdf, _, folder = cad
    crane = load(urdf, roles=ROLES, package_dirs=[folder])
    meshes = {g.name: g.meshPath for g in crane.visual_model.geometryObjects if g.meshPath
              and g.meshPath.lower().endswith(".stl")}
    assert meshes == {"Crab_LINK_0": str((folder / "crane_cad/meshes/crab.Stl").resolve()),
                      "Block_LINK_0": str((folder / "crane_cad/meshes/Block.STL").resolve())}
    assert any(g.meshPath.endswith("Block.STL") for g in crane.collision_model.geometryObjects)
    # the package folder itself on ROS_PACKAGE_PATH works as well as the folder holding it
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ROS_PACKAGE_PATH", str(folder / "crane_cad"))
        assert load(urdf, roles=ROLES).visual_model.ngeoms == crane.visual_model.ngeoms


def test_missing_package_is_one_clear_error(cad):
    urdf, _, _ = cad
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("ROS_PACKAGE_PATH", raising=False)
        with pytest.raises(DescriptionError, match="Block_LINK.*package://crane_cad/meshes/"
                                                   "Block.STL.*--package-dir"):
            load(urdf, roles=ROLES)
    result = runner.invoke(app, ["simulate", str(urdf), "--duration", "1"]
                           + [a for r, n in ROLES.items() for a in ("--role", f"{r}={n}")])
    assert result.exit_code == 2 and "package 'crane_cad'" in result.output


def test_meshes_drawn_in_the_scene(cad, tmp_path):
    urdf, _, folder = cad
    crane = load(urdf, roles=ROLES, package_dirs=[folder])
    window = RecordingWindow()
    traj = simulate(crane, duration=0.5)
    CraneScene(Visualizer(window=window), crane, traj).load()
    objects = [umsgpack.unpackb(c) for c in window.commands()]
    meshes = {o["path"].rsplit("/", 1)[1]: o["object"]["geometries"][0] for o in objects
              if o["type"] == "set_object" and "/visuals/" in o["path"]
              and o["object"]["geometries"][0].get("type") == "_meshfile"}
    assert sorted(meshes) == ["Block_LINK_0", "Crab_LINK_0"]
    assert {g["format"] for g in meshes.values()} == {"stl"}
    # both binary STL files embedded whole (the offline replay carries these same commands)
    assert [len(g["data"].data) for g in meshes.values()] == [84 + 50 * 12] * 2


def test_every_command_on_the_foreign_crane(cad, tmp_path):
    urdf, options, folder = cad
    # simulate: same run as the shipped crane, joint by joint
    run = tmp_path / "run.csv"
    _ok(["simulate", urdf, *options, "--duration", "4", "--wind", "const:10@90", "--q0",
         "Rev_Sway_A=0.05", "-o", run, "--stats", tmp_path / "stats.json"])
    shipped = simulate(load("shipyard_gantry"), wind="const:10@90", duration=4,
                       q0={"rope_1_sway_x": 0.05})
    frame = pd.read_csv(run)
    for old, new in JOINTS.items():
        np.testing.assert_allclose(frame[f"q_{new}"], shipped.q[:, shipped.joint_names.index(old)],
                                   atol=1e-12)
    assert "sway_peak_rad" in json.loads((tmp_path / "stats.json").read_text())
    # a controller finds its joints through the roles
    _ok(["simulate", urdf, *options, "--duration", "2", "--controller", "lqr", "--target", "1,0",
         "-o", tmp_path / "lqr.csv"])
    # braked carriages: the brakes are found by role, the brake force recorded per role
    _ok(["simulate", urdf, *options, "--duration", "2", "--wind", "const:20", "--carriages",
         "braked", "-o", tmp_path / "braked.csv"])
    assert pd.read_csv(tmp_path / "braked.csv")["carriage_force_gantry"].min() < -1e4
    # analyze: equilibrium, modes, LQR margins (the closed loop finds the joints by role)
    foreign = json.loads(_ok(["analyze", urdf, *options, "--wind", "10@90", "--json"]))
    ref = json.loads(_ok(["analyze", "shipyard_gantry", "--wind", "10@90", "--json"]))
    np.testing.assert_allclose(foreign["natural_frequencies_rad_s"],
                               ref["natural_frequencies_rad_s"], rtol=1e-9)
    assert foreign["phase_margin_deg"] == pytest.approx(ref["phase_margin_deg"], rel=1e-6)
    # urdf: checked with yourdfpy and loaded with its roles and meshes, printed as it is
    assert _ok(["urdf", urdf, *options]) == urdf.read_text()
    # view: the offline replay embeds the meshes
    html = tmp_path / "replay.html"
    _ok(["view", run, "--crane", urdf, *options, "--html", html])
    assert html.stat().st_size > 0
    # identify: the record of the foreign crane, parameters by role
    _ok(["identify", urdf, run, *options, "--fit", "pivot_damping", "--fixed-start"])
    # study models: every model of the hierarchy on the foreign crane, as on the shipped one
    study = ["--duration", "4", "--max-links", "1", "--scenario", "free"]
    _ok(["study", "models", urdf, *options, *study, "--q0", "Rev_Sway_A=0.1", "-o",
         tmp_path / "study"])
    _ok(["study", "models", "shipyard_gantry", *study, "--q0", "rope_1_sway_x=0.1", "-o",
         tmp_path / "study_ref"])
    mine, theirs = (pd.read_csv(tmp_path / d / "models.csv") for d in ("study", "study_ref"))
    assert list(mine["model"]) == list(theirs["model"]) and len(mine) >= 6
    np.testing.assert_allclose(mine["hook_error_peak_m"], theirs["hook_error_peak_m"],
                               rtol=1e-6, atol=1e-12)
    # sweep: the crane, its roles and package folder as run parameters
    sweep = tmp_path / "s.yaml"
    roles = ", ".join(f"role.{r}: {n}" for r, n in ROLES.items())
    sweep.write_text(f"name: foreign\nbase: {{crane: '{urdf}', duration: 2.0, controller: none,"
                     f" {roles}, package_dir: '{folder}', wind: 'const:{{wind_speed}}'}}\n"
                     "grid: {wind_speed: [5.0]}\n")
    out = _ok(["sweep", sweep, "-o", tmp_path / "r.csv", "--serial"])
    assert "1 run(s) done (0 failed)" in out


def test_mesh_formats_and_relative_paths(tmp_path):
    from crane_pin.model.meshes import resolve_mesh

    for name in ("part.OBJ", "part.Dae", "sub/part.stl"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text("x")
        assert resolve_mesh(name, tmp_path, [], "t") == (tmp_path / name).resolve()
    assert resolve_mesh(f"file://{tmp_path}/part.OBJ", None, [], "t") == tmp_path / "part.OBJ"
    with pytest.raises(DescriptionError, match="part.ply.*unsupported format"):
        resolve_mesh("part.ply", tmp_path, [], "t")
    with pytest.raises(DescriptionError, match="relative to the URDF's folder"):
        resolve_mesh("meshes/none.stl", tmp_path, [], "t")


_DAE = """<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
<asset><unit name="meter" meter="1"/><up_axis>Z_UP</up_axis></asset>
<library_geometries><geometry id="g"><mesh>
<source id="p"><float_array id="pa" count="9">0 0 0 1 0 0 0 1 0</float_array>
<technique_common><accessor source="#pa" count="3" stride="3"><param name="X" type="float"/>
<param name="Y" type="float"/><param name="Z" type="float"/></accessor></technique_common></source>
<vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
<triangles count="1"><input semantic="VERTEX" source="#v" offset="0"/><p>0 1 2</p></triangles>
</mesh></geometry></library_geometries>
<library_visual_scenes><visual_scene id="s"><node id="n"><instance_geometry url="#g"/></node>
</visual_scene></library_visual_scenes><scene><instance_visual_scene url="#s"/></scene></COLLADA>
"""


def test_obj_and_dae_meshes_load_and_are_embedded(tmp_path):
    # the trolley as an OBJ (relative path), the portal as a COLLADA file (package://): both
    # load into the geometry model and are embedded whole in the scene the replay carries
    import re

    urdf = write_cad_crane(tmp_path)
    meshes = tmp_path / "crane_cad" / "meshes"
    corners = [(x, y, z) for x in (-0.9, 0.9) for y in (-0.9, 0.9) for z in (-0.5, 0.5)]
    faces = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
    obj = "".join(f"v {x} {y} {z}\n" for x, y, z in corners)
    obj += "".join("f " + " ".join(map(str, f)) + "\n" for f in faces)
    (meshes / "crab.OBJ").write_text(obj)
    (meshes / "portal.dae").write_text(_DAE)
    text = urdf.read_text().replace("../meshes/crab.Stl", "../meshes/crab.OBJ")
    portal = re.search(r'<link name="Portal_LINK">.*?</link>', text, re.S).group(0)
    urdf.write_text(text.replace(portal, re.sub(
        r"<box [^>]*/>", '<mesh filename="package://crane_cad/meshes/portal.dae"/>', portal,
        count=1)))
    crane = load(urdf, roles=ROLES, package_dirs=[tmp_path])
    paths = {g.name: g.meshPath for g in crane.visual_model.geometryObjects}
    assert paths["Crab_LINK_0"] == str((meshes / "crab.OBJ").resolve())
    assert paths["Portal_LINK_0"] == str((meshes / "portal.dae").resolve())
    window = RecordingWindow()
    CraneScene(Visualizer(window=window), crane, simulate(crane, duration=0.2)).load()
    sent = {o["path"].rsplit("/", 1)[1]: o["object"] for o in map(umsgpack.unpackb,
                                                                   window.commands())
            if o["type"] == "set_object" and "/visuals/" in o["path"]}
    crab = sent["Crab_LINK_0"]["geometries"][0]
    assert crab["format"] == "obj" and crab["data"] == obj      # text formats as text
    portal = sent["Portal_LINK_0"]["object"]     # meshcat sends COLLADA as a mesh-file object
    assert portal["type"] == "_meshfile_object" and portal["format"] == "dae"
    assert portal["data"] == _DAE


@pytest.mark.parametrize("physics, model, duration", [("shipyard_gantry", "auto", 2.0),
                                                      ("shipyard_gantry_chain", "twin", 0.3)])
def test_mpc_on_the_foreign_crane_equals_the_shipped_one(tmp_path, physics, model, duration):
    """The NMPC on a user's crane (foreign names, meshes, role map) builds the same path as on
    the shipped crane and commands the same forces: the one-link twin on the move-blocked C
    condensing with DAQP's C API, the 8-link chain's full twin on the same QP path with the
    Pinocchio linearisation (one Jacobian per move block)."""
    from mpc.crane.controller import CraneMPC

    foreign = load(write_cad_crane(tmp_path, physics), roles=ROLES, package_dirs=[tmp_path])
    shipped = load(physics)
    # the chain twin uncompiled, as in its other tests: gcc would build its RK4 map for this
    # test alone (1.3 MB of C, ~50 s), and the C it generates is the same on both cranes
    options = {"compile_stage": False} if model == "twin" else None
    runs = []
    for crane in (foreign, shipped):
        ctrl = CraneMPC(crane, [5.0, 0.0], forecast="persistence", model=model,
                        max_wall_ms=np.inf, nmpc_options=options)
        traj = simulate(crane, ctrl, wind="const:10@30", duration=duration)
        runs.append((ctrl, traj))
    (c_f, t_f), (c_s, t_s) = runs
    assert c_f.nmpc.qp_path == c_s.nmpc.qp_path
    assert "move blocking" in c_f.nmpc.qp_path and c_f.model.name.startswith("twin")
    assert c_f.summary()["fallbacks"] == 0
    np.testing.assert_allclose(t_f.u, t_s.u, rtol=1e-9, atol=1e-6)  # [N]
