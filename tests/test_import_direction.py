"""The data flows one way: the physics core never imports ``mpc``, the viewer or the CLI, and
``mpc`` never imports the viewer or the CLI. Each import runs in a fresh interpreter."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

# ``crane_pin`` itself imports description, model, dynamics, wind, simulation and analysis.
CORE = ["crane_pin", "crane_pin.simulation.metrics", "crane_pin.symbolic", "crane_pin.reference",
        "crane_pin.sweep", "crane_pin.identify", "crane_pin.studies.ropes"]
REPO = Path(__file__).resolve().parent.parent
#: The one documented exception: a sweep task looks its controller factory up at run time.
LAZY_ALLOWED = {"crane_pin/sweep/task.py"}


def _loaded(module: str) -> list[str]:
    code = (f"import json, sys; import {module}; "
            "print(json.dumps(sorted(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("module", CORE)
def test_core_never_imports_mpc_view_or_cli(module):
    bad = [m for m in _loaded(module) if m.split(".")[0] == "mpc"
           or m.startswith(("crane_pin.view", "crane_pin.cli"))]
    assert not bad, f"{module} pulls in {bad}"


def test_mpc_never_imports_view_or_cli():
    bad = [m for m in _loaded("mpc") if m.startswith(("crane_pin.view", "crane_pin.cli"))]
    assert not bad, f"mpc pulls in {bad}"


def test_core_sources_do_not_import_downstream_even_lazily():
    """Catches imports inside functions, which a fresh-interpreter import cannot see."""
    pattern = re.compile(r"^\s*(from|import)\s+(mpc\b|crane_pin\.(view|cli)\b)", re.M)
    offenders = []
    for path in sorted((REPO / "crane_pin").rglob("*.py")):
        rel = path.relative_to(REPO).as_posix()
        if rel.startswith(("crane_pin/view/", "crane_pin/cli/")) or rel in LAZY_ALLOWED:
            continue
        offenders += [f"{rel}: {m.group(0).strip()}" for m in pattern.finditer(path.read_text())]
    assert not offenders, offenders
