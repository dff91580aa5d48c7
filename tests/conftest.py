"""Test-suite policy: in CI (``CI`` set, as ``.ci/run`` runs) a skipped test is a failure; every
test has a timeout (``timeout`` in pyproject.toml, pytest-timeout); ``-m "not slow"`` is the quick
subset.

Tests that need gcc (compiled CasADi code) or Chromium (browser checks of the viewer) skip on a
developer's machine that lacks them; ``tests/setup.sh`` installs both, so in CI a skip means a
broken set-up and must not pass silently.
"""

from __future__ import annotations

import os

import pytest

_skipped: list[str] = []

#: Test modules marked ``slow`` as a whole, and why: each starts a dask cluster, a browser, a C
#: compiler, fresh interpreters or server processes, or runs closed loops of the NMPC. A single
#: slow test elsewhere carries ``@pytest.mark.slow`` itself.
SLOW_MODULES = {
    "test_sweep_runner.py": "dask LocalCluster",
    "test_sweep_fastpath.py": "compiles the CasADi twin with gcc",
    "test_symbolic_codegen.py": "compiles generated C code with gcc",
    "test_view_browser.py": "headless Chromium",
    "test_processes.py": "server processes killed by signals",
    "test_import_direction.py": "one fresh interpreter per package",
    "test_crane_mpc.py": "closed-loop NMPC runs",
    "test_crane_mpc_cranes.py": "closed-loop NMPC runs",
    "test_crane_mpc_derivatives.py": "NMPC derivatives on several cranes",
    "test_multirope_study.py": "the rope study end to end",
    "test_study_forecast.py": "the forecast study end to end",
    "test_mujoco_crosscheck.py": "a second physics engine",
}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        _skipped.append(f"{report.nodeid}: {reason}")


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if os.environ.get("CI") and _skipped and exitstatus == 0:
        session.exitstatus = 1


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    if os.environ.get("CI") and _skipped:
        terminalreporter.write_line("CI: skipped tests count as failures (tests/setup.sh "
                                    "installs what they need):", red=True)
        for line in _skipped:
            terminalreporter.write_line(f"  {line}", red=True)
