"""The bad-input probe of issue 15, kept as tests: each input once crashed with a traceback, was
accepted silently or took unbounded memory. Every one must now exit 2 with one line naming the
file, field or value (``crane-pin: error: ...``), before any simulation or allocation."""

from __future__ import annotations

import re

import pytest
from typer.testing import CliRunner

from crane_pin.cli import app
from crane_pin.description import shipped_spec, to_urdf
from crane_pin.exceptions import DescriptionError
from crane_pin.io import OutputError, atomic_write
from crane_pin.model import load, load_urdf_string

BASE = to_urdf(shipped_spec("shipyard_gantry"))
YAML = shipped_spec("shipyard_gantry").to_yaml()
runner = CliRunner()


def fails_cleanly(args: list[str], pattern: str) -> str:
    result = runner.invoke(app, args)
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        f"traceback: {result.exception!r}")
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.startswith("crane-pin: error")]
    assert len(lines) == 1, result.output
    assert re.search(pattern, lines[0]), lines[0]
    return lines[0]


def edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


_GANTRY_ORIGIN = '<origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>'
_EXTRA_JOINTS = "".join(f'  <link name="x{i}"/>\n  <joint name="xj{i}" type="fixed"><parent '
                        f'link="world"/><child link="x{i}"/></joint>\n' for i in range(130))
URDF_CASES = {
    "cda text": (('cda="60.0"', 'cda="big"'), r"'cda' must be a finite number, got 'big'"),
    "xyz text": ((_GANTRY_ORIGIN, '<origin xyz="a b c" rpy="0 0 0"/>'),
                 r"joint 'gantry_travel'.*'xyz' must be 3 finite numbers, got 'a b c'"),
    "xyz two values": ((_GANTRY_ORIGIN, '<origin xyz="0 0" rpy="0 0 0"/>'),
                       r"'xyz' must be 3 finite numbers, got '0 0'"),
    "zero axis": (('<axis xyz="0.0 1.0 0.0"/>', '<axis xyz="0 0 0"/>'),
                  r"joint 'trolley_travel' <axis>: 'xyz' is the zero vector"),
    "initial position text": (("</robot>", '<crane_pin:initial_position joint="rope_1_sway_x" '
                                           'value="abc"/></robot>'),
                              r"'value' must be a finite number, got 'abc'"),
    "negative inertia": (('ixx="32399.999999999996"', 'ixx="-5"'),
                         r"link 'trolley' <inertia>: not positive semi-definite"),
    "nan inertia": (('ixx="32399.999999999996"', 'ixx="nan"'),
                    r"link 'trolley' <inertia>: 'ixx' must be a finite number, got 'nan'"),
    "impossible inertia": (('ixx="32399.999999999996"', 'ixx="1e9"'),
                           r"triangle inequality"),
    "negative damping": (('damping="5000.0"', 'damping="-5"'),
                         r"joint 'gantry_travel' <dynamics>: 'damping' must be >= 0"),
    "drive velocity 0": (('velocity="0.67"', 'velocity="0"'),
                         r"gantry joint 'gantry_travel': <limit> velocity must be > 0"),
    "hook above suspension": (('<origin xyz="0.0 0.0 -25.0" rpy="0 0 0"/>',
                               '<origin xyz="0.0 0.0 5.0" rpy="0 0 0"/>'),
                              r"hook 'hook' hangs .* above its suspension point"),
    "two parents": (("</robot>", '<joint name="loop" type="fixed"><parent link="hook"/><child '
                                 'link="gantry"/></joint></robot>'),
                    r"link 'gantry' has two parent joints; a URDF is a tree"),
    "cycle": (("</robot>", '<joint name="loop" type="fixed"><parent link="hook"/><child '
                           'link="world"/></joint></robot>'),
              r"the joints form a cycle"),
    "too many joints": (("</robot>", _EXTRA_JOINTS + "</robot>"),
                        r"135 joints; crane-pin models have at most 128"),
}


@pytest.mark.parametrize("case", URDF_CASES)
def test_bad_urdf(tmp_path, case):
    (old, new), pattern = URDF_CASES[case]
    path = tmp_path / "bad.urdf"
    path.write_text(edit(BASE, old, new))
    line = fails_cleanly(["simulate", str(path), "-o", str(tmp_path / "r.csv")], pattern)
    assert "bad.urdf" in line
    assert not (tmp_path / "r.csv").exists()


def test_two_roles_on_one_joint(tmp_path):
    path = tmp_path / "c.urdf"
    path.write_text(BASE)
    fails_cleanly(["simulate", str(path), "--role", "gantry=trolley_travel", "-o",
                   str(tmp_path / "r.csv")], r"roles \['gantry', 'trolley'\] all name joint")


@pytest.mark.parametrize("suffix", [".urdf", ".yaml"])
def test_not_utf8(tmp_path, suffix):
    path = tmp_path / f"bad{suffix}"
    text = BASE if suffix == ".urdf" else YAML
    path.write_bytes(text.encode().replace(b"shipyard_gantry", b"ship\xff\xfe", 1))
    fails_cleanly(["simulate", str(path), "-o", str(tmp_path / "r.csv")],
                  r"bad\.(urdf|yaml).*(UTF-8|utf-8)")


SPEC_CASES = {
    "size text": (("size:\n  - 3.0\n  - 3.0\n  - 2.0", "size: big"),
                  r"hook: field 'size' must be a list of 3 numbers, got 'big'"),
    "boolean as text": (("point_mass: false", "point_mass: 'no'"),
                        r"hook: field 'point_mass' must be true or false, got 'no'"),
    "number as text": (("mass: 20000.0", "mass: heavy"),
                       r"hook: field 'mass' must be a number, got 'heavy'"),
    "rope too long a chain": (("n_links: 1", "n_links: 500"),
                              r"'n_links' must be an integer from 1 to 60, got 500"),
}


@pytest.mark.parametrize("case", SPEC_CASES)
def test_bad_spec(tmp_path, case):
    (old, new), pattern = SPEC_CASES[case]
    path = tmp_path / "bad.yaml"
    path.write_text(edit(YAML, old, new))
    fails_cleanly(["simulate", str(path), "-o", str(tmp_path / "r.csv")], pattern)


def test_a_name_with_quotes_is_escaped_in_the_urdf(tmp_path):
    path = tmp_path / "q.yaml"
    path.write_text(edit(YAML, "name: shipyard_gantry", "name: 'ship\"yard <&> crane'"))
    assert load(path).name == 'ship"yard <&> crane'


WIND_CASES = {
    "negative seed": ("kaimal:12:seed=-1", r"seed=-1.*a seed must be an integer >= 0"),
    "ti and sigma": ("kaimal:12:ti=0.1:sigma=2", r"give ti= or sigma=, not both"),
    "5000 m/s": ("const:5000", r"5000.*exceeds 120 m/s"),
    "13 TiB of samples": ("kaimal:12:dt=1e-9", r"3\.6e\+12 samples; at most 2e\+07"),
    "a device": ("file:/dev/zero", r"/dev/zero' is not a regular file"),
}


@pytest.mark.parametrize("case", WIND_CASES)
def test_bad_wind(tmp_path, case):
    spec, pattern = WIND_CASES[case]
    fails_cleanly(["simulate", "shipyard_gantry", "--wind", spec, "-o", str(tmp_path / "r.csv")],
                  pattern)


@pytest.mark.parametrize("text, pattern", [
    ("t,wind_x,wind_x\n0,1,2\n", r"column 'wind_x' appears twice"),
    ("t,wind_x,wind_y\n0,1,2,3\n", r"line 2: 4 values, the header has only 3 columns"),
    ("root:x:0:0:root:/root:/bin/bash-and-a-long-tail-of-text\n", r"missing column"),
])
def test_bad_wind_file(tmp_path, text, pattern):
    path = tmp_path / "w.csv"
    path.write_text(text)
    line = fails_cleanly(["simulate", "shipyard_gantry", "--wind", f"file:{path}", "-o",
                          str(tmp_path / "r.csv")], pattern)
    assert "long-tail-of-text" not in line  # a foreign file is quoted to 40 characters only


def test_a_repeated_option_value_is_refused(tmp_path):
    fails_cleanly(["simulate", "shipyard_gantry", "--q0", "rope_1_sway_x=0.1", "--q0",
                   "rope_1_sway_x=0.2", "-o", str(tmp_path / "r.csv")],
                  r"--q0 rope_1_sway_x given twice")


SWEEP_CASES = {
    "envelope not a mapping": ("base: {duration: 1}\ngrid: {seed: [1]}\nenvelope: 5\n", [],
                               r"envelope: must be a mapping"),
    "misspelt parameter": ("base: {durration: 1}\ngrid: {seed: [1]}\n", [],
                           r"'durration'.*did you mean 'duration'"),
    "misspelt spec field": ("base: {duration: 1}\ngrid: {hook.mas: [1000]}\n", [],
                            r"'hook.mas'.*did you mean 'hook.mass'"),
    "a module to import": ("base: {duration: 1, controller: 'os:system'}\ngrid: {dt: [0.1]}\n",
                           [], r"controller 'os:system': a sweep file cannot name a module"),
    "1e11 runs": ("grid: {a: {range: 100000}, b: {range: 100000}, c: {range: 10}}\n", [],
                  r"grid: 1e\+11 runs \(100000 x 100000 x 10\); a sweep has at most 1e\+06"),
    "huge range": ("grid: {a: {range: 1000000000000}}\n", [], r"1e\+12 values"),
    "scheduler not a url": ("grid: {dt: [0.1]}\n", ["--scheduler", "notaurl"],
                            r"--scheduler 'notaurl': expected an address like tcp://HOST:PORT"),
    "dashboard not host:port": ("grid: {dt: [0.1]}\n", ["--dashboard", "nonsense:xx"],
                                r"--dashboard 'nonsense:xx': expected HOST:PORT"),
}


@pytest.mark.parametrize("case", SWEEP_CASES)
def test_bad_sweep(tmp_path, case):
    text, extra, pattern = SWEEP_CASES[case]
    path = tmp_path / "s.yaml"
    path.write_text(text)
    out = tmp_path / "r.csv"
    fails_cleanly(["sweep", str(path), "-o", str(out), *extra], pattern)
    assert not out.exists()  # refused before the first run


def test_a_write_error_names_the_file(tmp_path):
    target = tmp_path / "no" / "such" / "dir" / "out.csv"
    with pytest.raises(OutputError, match=re.escape(str(target)) + r": cannot write"):
        with atomic_write(target) as fh:
            fh.write("x")


def test_an_interrupted_write_leaves_the_old_file(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("complete\n")
    with pytest.raises(RuntimeError), atomic_write(target) as fh:
        fh.write("half")
        raise RuntimeError("cut")
    assert target.read_text() == "complete\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


def test_load_api_raises_the_project_error():
    with pytest.raises(DescriptionError, match="zero vector"):
        load_urdf_string(edit(BASE, '<axis xyz="0.0 1.0 0.0"/>', '<axis xyz="0 0 0"/>'))


def test_a_missing_extra_names_what_to_install(tmp_path, monkeypatch):
    import crane_pin.extras as extras

    monkeypatch.setattr(extras, "find_spec", lambda name: None)
    path = tmp_path / "s.yaml"
    path.write_text("grid: {dt: [0.1]}\n")
    fails_cleanly(["sweep", str(path), "-o", str(tmp_path / "r.csv")],
                  r"needs the \[sweep\] extra \(missing: distributed\): "
                  r"pip install 'crane-pin\[sweep\]'")
    fails_cleanly(["envelope", str(tmp_path / "r.csv"), "--tolerance", "0.1"],
                  r"crane-pin envelope needs the \[sweep\] extra \(missing: pandas\)")


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_trajectory_files_are_written_whole_and_a_truncated_one_is_refused(tmp_path, suffix):
    from crane_pin.exceptions import TrajectoryError
    from crane_pin.simulation import Trajectory, simulate

    path = tmp_path / f"run{suffix}"
    simulate(load("shipyard_gantry"), duration=0.5).save(path)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary left behind
    assert len(Trajectory.load(path)) > 1
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(TrajectoryError, match=re.escape(str(path))):
        Trajectory.load(path)


def test_a_step_beyond_the_rk4_limit_is_warned(tmp_path):
    out = tmp_path / "r.csv"
    result = runner.invoke(app, ["simulate", "inteco_3d_crane", "--duration", "0.05", "--dt",
                                 "0.01", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "warning: --dt 0.01 s is beyond RK4's stability limit" in result.output
    result = runner.invoke(app, ["simulate", "shipyard_gantry", "--duration", "0.2", "--dt",
                                 "0.05", "-o", str(out)])
    assert "warning" not in result.output
    speed = re.search(r"([\d.e+-]+)x real time", result.output)
    assert speed and float(speed.group(1)) > 0  # a real figure, not "0x"


def test_an_html_replay_needs_an_html_name(tmp_path):
    fails_cleanly(["view", str(tmp_path / "run.csv"), "--html", str(tmp_path / "a.png")],
                  r"--html .*a\.png: the replay is an HTML page")
    assert not (tmp_path / "a.png").exists()


def test_urdf_of_an_unknown_name_lists_the_shipped_cranes():
    fails_cleanly(["urdf", "shipyard"], r"shipyard: not a shipped crane \(inteco_3d_crane, "
                                        r"shipyard_gantry")


def test_simulate_and_analyze_read_one_wind_grammar(tmp_path):
    """``--wind`` takes the same SPEC in both commands: ``const:10`` and the bare ``10`` alike."""
    import json

    runs = {}
    for spec in ("const:10@90", "10@90"):
        out = tmp_path / f"{spec.replace(':', '_')}.csv"
        result = runner.invoke(app, ["simulate", "shipyard_gantry", "--wind", spec,
                                     "--duration", "0.1", "-o", str(out)])
        assert result.exit_code == 0, result.output
        runs[spec] = out.read_bytes()
        result = runner.invoke(app, ["analyze", "shipyard_gantry", "--wind", spec, "--json"])
        assert result.exit_code == 0, result.output
        sway = json.loads(result.output)["equilibrium_sway_rad"]
        assert sway[0] == pytest.approx(0.0, abs=1e-9) and sway[1] > 0.01  # blown towards +y
        runs[spec + " analyze"] = sway
    assert runs["const:10@90"] == runs["10@90"]
    assert runs["const:10@90 analyze"] == runs["10@90 analyze"]
    # analyze linearises about the mean wind of any spec, turbulence included
    result = runner.invoke(app, ["analyze", "shipyard_gantry", "--wind", "kaimal:10:ti=0.1@90",
                                 "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["equilibrium_sway_rad"] == pytest.approx(
        runs["10@90 analyze"], rel=1e-9)


def test_a_plot_needs_an_image_name(tmp_path):
    out = tmp_path / "w.csv"
    fails_cleanly(["wind", "const:5", "--points", "0,0,10", "--duration", "1", "-o", str(out),
                   "--plot", str(tmp_path / "w.csv.txt")], r"--plot .*w\.csv\.txt: a plot is "
                                                           r"written as \.png, \.svg, \.pdf")
    assert not out.exists()  # refused before any work


def test_an_atomic_file_gets_the_permissions_of_a_new_file(tmp_path):
    import os

    from crane_pin.io import atomic_path

    mask = os.umask(0o027)
    try:
        with atomic_write(tmp_path / "a.txt") as fh:
            fh.write("a")
        with atomic_path(tmp_path / "b.npz") as tmp:
            assert tmp.suffix == ".npz" and tmp.parent == tmp_path
            tmp.write_bytes(b"b")
    finally:
        os.umask(mask)
    for name in ("a.txt", "b.npz"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o640, name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.npz"]


@pytest.mark.parametrize("command", [["view", "{f}", "--html", "{d}/x.html"],
                                     ["plot", "{f}", "-o", "{d}/p"],
                                     ["identify", "shipyard_gantry", "{f}"]])
def test_a_binary_file_given_as_a_run_is_refused(tmp_path, command):
    path = tmp_path / "run.csv"
    path.write_bytes(b"t,q_a\n\xff\xfe\x00garbage\n")
    args = [a.replace("{f}", str(path)).replace("{d}", str(tmp_path)) for a in command]
    fails_cleanly(args, r"run\.csv: not a crane-pin trajectory CSV \(UnicodeDecodeError")
