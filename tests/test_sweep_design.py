"""SWEEP.yaml designs: grid size and order, random reproducibility, stable run ids, errors."""

import hashlib
import json

import pytest

from crane_pin.exceptions import SweepError
from crane_pin.sweep.design import RUN_ID, SweepSpec, run_id


def test_grid_is_full_factorial_with_base_overridden():
    spec = SweepSpec.from_dict({
        "base": {"duration": 10.0, "seed": 99, "controller": "none"},
        "grid": {"wind_speed": [2.0, 4.0, 6.0], "seed": {"range": [1, 5, 2]},
                 "rope.length": {"linspace": [10, 20, 3]}},
    })
    runs = spec.runs()
    assert len(runs) == 3 * 2 * 3
    # last axis fastest, base value of 'seed' replaced by the grid's
    assert [r["rope.length"] for r in runs[:3]] == [10.0, 15.0, 20.0]
    assert {r["seed"] for r in runs} == {1, 3}
    assert all(r["duration"] == 10.0 and r["controller"] == "none" for r in runs)
    assert len({r[RUN_ID] for r in runs}) == len(runs)


def test_run_id_is_sha256_of_sorted_parameters():
    params = {"wind_speed": 4.0, "crane": "shipyard_gantry", "seed": 3}
    text = '{"crane":"shipyard_gantry","seed":3,"wind_speed":4.0}'
    assert run_id(params) == hashlib.sha256(text.encode()).hexdigest()[:16]
    assert run_id(dict(reversed(list(params.items())))) == run_id(params)
    assert run_id({**params, "seed": 4}) != run_id(params)
    spec = SweepSpec.from_dict({"grid": {"seed": [3]}, "base": {"wind_speed": 4.0,
                                                              "crane": "shipyard_gantry"}})
    assert spec.runs()[0][RUN_ID] == run_id(json.loads(text))


def test_random_design_is_reproducible_and_in_range():
    data = {"random": {"n": 50, "seed": 7, "parameters": {
        "wind_speed": {"uniform": [2, 20]}, "seed": {"integers": [0, 1000]},
        "controller": {"choice": ["none", "mpc"]}}}}
    a, b = SweepSpec.from_dict(data).runs(), SweepSpec.from_dict(data).runs()
    assert a == b and len(a) == 50
    assert all(2 <= r["wind_speed"] < 20 and 0 <= r["seed"] < 1000 for r in a)
    assert {r["controller"] for r in a} == {"none", "mpc"}
    other = SweepSpec.from_dict({**data, "random": {**data["random"], "seed": 8}}).runs()
    assert other != a


def test_repeated_points_are_one_run():
    spec = SweepSpec.from_dict({"grid": {"seed": [1, 1, 2]}})
    assert [r["seed"] for r in spec.runs()] == [1, 2]


@pytest.mark.parametrize("data, words", [
    ({"base": {}}, "exactly one of 'grid' or 'random'"),
    ({"grid": {}, "random": {}}, "exactly one"),
    ({"grid": {"seed": []}}, "seed: empty list"),
    ({"grid": {"seed": {"range": "x"}}}, "range takes"),
    ({"grid": {"x": [1]}, "colour": 1}, "unknown key(s) ['colour']"),
    ({"random": {"n": 0, "parameters": {"a": {"uniform": [0, 1]}}}}, "random.n"),
    ({"random": {"n": 3, "parameters": {"a": {"normal": [0, 1]}}}}, "unknown distribution"),
    ({"random": {"n": 3, "parameters": {"a": {"uniform": [2, 1]}}}}, "low < high"),
    ({"grid": {"x": [[1, 2]]}}, "number or a string"),
])
def test_bad_sweep_files_name_the_key(data, words):
    with pytest.raises(SweepError, match=None) as err:
        SweepSpec.from_dict(data, source="s.yaml")
    assert words in str(err.value) and "s.yaml" in str(err.value)


@pytest.mark.parametrize("text, words", [
    ("grid: {wind_speed: [2, .nan]}", "grid wind_speed: non-finite value nan"),
    ("grid: {wind_speed: .inf}", "grid wind_speed: non-finite value inf"),
    ("grid: {wind_speed: {linspace: [.nan, 4, 3]}}", "grid wind_speed: linspace start and stop"),
    ("grid: {x: [1]}\nbase: {ti: .nan}", "base.ti: non-finite"),
    ("random: {n: 3, parameters: {wind_speed: {uniform: [0, .inf]}}}",
     "random.parameters wind_speed: uniform bounds must be finite"),
    ("random: {n: 3, parameters: {ti: {loguniform: [0.1, .nan]}}}",
     "random.parameters ti: loguniform bounds must be finite"),
    ("random: {n: 3, parameters: {ti: {choice: [0.1, -.inf]}}}", "ti: non-finite value -inf"),
])
def test_non_finite_design_values_are_rejected_naming_the_key(tmp_path, text, words):
    path = tmp_path / "s.yaml"
    path.write_text(text + "\n")
    with pytest.raises(SweepError) as err:
        SweepSpec.from_yaml(path)
    assert words in str(err.value) and "s.yaml" in str(err.value)


def test_yaml_file_errors(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("grid: [unclosed\n")
    with pytest.raises(SweepError, match="bad.yaml: not valid YAML"):
        SweepSpec.from_yaml(bad)
    with pytest.raises(SweepError, match="cannot read"):
        SweepSpec.from_yaml(tmp_path / "missing.yaml")


def test_example_sweep_file_parses():
    from pathlib import Path

    spec = SweepSpec.from_yaml(Path(__file__).parents[1] / "examples" / "sweep_wind.yaml")
    assert len(spec.runs()) == 8 * 10 * 2
    assert spec.envelope["tolerance"] > 0
