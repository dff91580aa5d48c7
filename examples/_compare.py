"""Shared by the examples: run every controller on a scenario, print the table, save plots."""

from __future__ import annotations

from pathlib import Path

from crane_pin.cli.demo import compare as _compare


def compare(scenario, outdir: str = "example-output") -> list[dict]:
    """Every controller on ``scenario``: table on stdout, files in ``outdir/<scenario>``."""
    return _compare(scenario, Path(outdir) / scenario.name)
