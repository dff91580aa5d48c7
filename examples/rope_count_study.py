"""Rope-count study: how 1, 2 or 4 ropes and their reeving change hook sway and twist in wind.

Run ``python examples/rope_count_study.py [OUT_DIR]`` (about 15 min on two cores: 30 runs of
600 s, half of them under the MPC); the same as ``crane-pin study ropes -o OUT_DIR``.
"""

import sys
from pathlib import Path

from crane_pin.studies.ropes import plot_study, rope_study, table
from mpc import make_controller

out = Path(sys.argv[1] if len(sys.argv) > 1 else "rope_study")
out.mkdir(parents=True, exist_ok=True)
rows = rope_study(speeds=(10.0, 15.0, 20.0), duration=600.0, controllers=("none", "mpc"),
                  progress=print, controller_factory=make_controller)
(out / "ropes.md").write_text(table(rows))
plot_study(rows, out / "ropes.png")
print(table(rows))
