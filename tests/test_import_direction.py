"""The data flows one way: the physics core never imports ``mpc``, the viewer or the CLI, and
``mpc`` never imports the viewer or the CLI. Each import runs in a fresh interpreter."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

# ``crane_pin`` itself imports description, model, dynamics, wind, simulation and analysis.
CORE = ["crane_pin", "crane_pin.description", "crane_pin.model", "crane_pin.dynamics",
        "crane_pin.wind", "crane_pin.simulation", "crane_pin.analysis",
        "crane_pin.simulation.metrics", "crane_pin.symbolic", "crane_pin.reference",
        "crane_pin.sweep", "crane_pin.identify", "crane_pin.studies.ropes",
        "crane_pin.studies.models", "crane_pin.io",
        "crane_pin.children"]
REPO = Path(__file__).resolve().parent.parent
#: An import written as a statement, or through importlib / __import__ with a literal name.
_DOWNSTREAM = r"(mpc\b|crane_pin\.(view|cli)\b)"
_PATTERNS = [re.compile(rf"^\s*(from|import)\s+{_DOWNSTREAM}", re.M),
             re.compile(rf"(import_module|__import__)\(\s*[rbuf]?['\"]{_DOWNSTREAM}")]


def _loaded(module: str) -> list[str]:
    code = (f"import json, sys; import {module}; "
            "print(json.dumps(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def loaded() -> dict[str, list[str]]:
    """:func:`_loaded` of every module the tests ask about, each in its own fresh interpreter,
    two interpreters at a time (the 2-core machine's cores; the tests used to start them one
    by one, ``mpc``'s twice); the slowest, the viewer's, first."""
    modules = ["crane_pin.view", "mpc", *CORE]
    with ThreadPoolExecutor(2) as pool:
        return dict(zip(modules, pool.map(_loaded, modules)))


@pytest.mark.parametrize("module", CORE)
def test_core_never_imports_mpc_view_or_cli(module, loaded):
    bad = [m for m in loaded[module] if m.split(".")[0] == "mpc"
           or m.startswith(("crane_pin.view", "crane_pin.cli"))]
    assert not bad, f"{module} pulls in {bad}"


def test_mpc_does_not_pull_python_control_or_matplotlib(loaded):
    heavy = [m for m in loaded["mpc"] if m.split(".")[0] in ("control", "matplotlib")]
    assert not heavy, f"import mpc pulls in {heavy[:5]}"


def test_mpc_never_imports_view_or_cli(loaded):
    bad = [m for m in loaded["mpc"] if m.startswith(("crane_pin.view", "crane_pin.cli"))]
    assert not bad, f"mpc pulls in {bad}"


def _lazy_imports(folder: str, downstream: re.Pattern[str] | None = None) -> list[str]:
    offenders = []
    for path in sorted((REPO / folder).rglob("*.py")):
        rel = path.relative_to(REPO).as_posix()
        if rel.startswith(("crane_pin/view/", "crane_pin/cli/")):
            continue
        text = path.read_text()
        for pattern in _PATTERNS:
            offenders += [f"{rel}: {m.group(0).strip()}" for m in pattern.finditer(text)
                          if downstream is None or downstream.search(m.group(0))]
    return offenders


def test_core_sources_do_not_import_downstream_even_lazily():
    """Catches imports inside functions (also through ``importlib.import_module``), which a
    fresh-interpreter import cannot see."""
    offenders = _lazy_imports("crane_pin")
    assert not offenders, offenders


def test_mpc_sources_do_not_import_view_or_cli_even_lazily():
    offenders = _lazy_imports("mpc", re.compile(r"crane_pin\.(view|cli)"))
    assert not offenders, offenders


def test_the_pattern_sees_import_module():
    text = 'mod = importlib.import_module("mpc")\nimport mpc.crane.baselines\n'
    assert [p.findall(text) != [] for p in _PATTERNS] == [True, True]


def test_view_never_imports_mpc(loaded):
    offenders = [m for m in loaded["crane_pin.view"] if m.split(".")[0] == "mpc"]
    assert not offenders, f"crane_pin.view pulls in {offenders}"
    pattern = re.compile(r"mpc\b")
    for path in sorted((REPO / "crane_pin" / "view").rglob("*.py")):
        for p in _PATTERNS:
            hits = [m.group(0) for m in p.finditer(path.read_text()) if pattern.search(m.group(0))]
            assert not hits, f"{path.relative_to(REPO)}: {hits}"
