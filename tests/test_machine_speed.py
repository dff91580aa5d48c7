"""benchmarks/machine_speed.py: the steps sorted by the machine-speed probe beside them."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from machine_speed import Probed, probe_ms, speed_split  # noqa: E402


def test_steps_are_split_by_the_probe_beside_them():
    rng = np.random.default_rng(0)
    slow = rng.random(400) < 0.4  # the machine's slow phase: everything 1.7x
    probes = 0.3 * np.where(slow, 1.7, 1.0) * (1 + 0.03 * rng.standard_normal(400))
    steps = 0.45 * np.where(slow, 1.7, 1.0) * (1 + 0.03 * rng.standard_normal(400))
    s = speed_split(steps, probes, skip_first=False)
    assert s["normal_steps"] == (~slow).sum() and s["slow_steps"] == slow.sum()
    assert s["normal_median"] == pytest.approx(np.median(steps[~slow]))
    assert s["step_ratio"] == pytest.approx(1.7, rel=0.03)
    assert s["probe_ratio"] == pytest.approx(1.7, rel=0.03)
    # probes that never saw the fast speed: every step counts as normal, the slow figure stands
    s = speed_split(steps[slow], probes[slow], skip_first=False)
    assert s["slow_steps"] == 0 and s["normal_median"] == pytest.approx(np.median(steps[slow]))
    # against a whole run's fast mode they are all slow
    s = speed_split(steps[slow], probes[slow], skip_first=False, fast_ms=0.3)
    assert s["normal_steps"] == 0 and s["slow_median"] == pytest.approx(np.median(steps[slow]))
    with pytest.raises(ValueError, match="3 steps but 2 probes"):
        speed_split([1, 2, 3], [1, 2], skip_first=False)


def test_the_probed_controller_is_the_controller_with_a_probe_before_each_call():
    calls = []

    class Controller:
        control_dt = 0.1

        def __call__(self, t):
            calls.append(t)
            return 2 * t

    probed = Probed(Controller())
    assert probed(1.5) == 3.0 and probed(2.0) == 4.0
    assert calls == [1.5, 2.0] and len(probed.probes) == 2 and min(probed.probes) > 0
    assert probed.control_dt == 0.1
    assert probe_ms() > 0
