"""Test-suite policy: in CI (``CI`` set, as ``.ci/run`` runs) a skipped test is a failure.

Tests that need gcc (compiled CasADi code) or Chromium (browser checks of the viewer) skip on a
developer's machine that lacks them; ``tests/setup.sh`` installs both, so in CI a skip means a
broken set-up and must not pass silently.
"""

from __future__ import annotations

import os

import pytest

_skipped: list[str] = []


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
