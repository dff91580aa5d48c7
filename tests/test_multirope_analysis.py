"""Linear analysis of multi-rope blocks: equilibrium on the loops, modes on the manifold.

The closed-loop model is linearised by differences and restricted to the loop-consistent
deviations (the independent coordinates); its sway and twist frequencies must equal the closed
forms of :mod:`crane_pin.reference.multirope` (derived from the geometry alone).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

import crane_pin.cli.analyze  # noqa: F401  (registers the command)
from crane_pin.analysis import equilibrium, linearize
from crane_pin.analysis.transfer import modes
from crane_pin.cli.app import app
from crane_pin.description import CraneSpec, to_urdf
from crane_pin.dynamics.constrained import dynamics_for
from crane_pin.model import load, load_urdf_string
from crane_pin.reference.multirope import sway_frequency, twist_frequency

M, H, K, SPREAD = 20000.0, 24.0, 3.0, 2.0
IY = M * (9.0 + 4.0) / 12     # 3 × 3 × 2 m box
IZ = M * (9.0 + 9.0) / 12


def _inclined():
    heavy = dict(mass=1e9, lower=-100, upper=100, force_limit=1e5, speed_limit=1)
    spec = CraneSpec.from_dict(dict(
        name="inclined", height=50.0, gantry=heavy, trolley=heavy | {"lower": -25, "upper": 25},
        rope=dict(length=25.0, mass_per_length=1e-3), hook=dict(mass=M, size=[3.0, 3.0, 2.0]),
        ropes=dict(count=4, top_spread=[K * SPREAD] * 2, block_spread=[SPREAD] * 2)))
    return load_urdf_string(to_urdf(spec))


def test_modes_of_inclined_four_ropes_match_the_closed_forms():
    crane = _inclined()
    eq = equilibrium(crane)
    assert dynamics_for(crane).constraint_gaps(eq.q).max() < 1e-8
    sys = linearize(crane, at=eq, inputs="acceleration")
    # travel axes + block x, y, yaw: the loops fix the rest
    assert sys.state_labels[:5] == ["gantry_travel", "trolley_travel", "block_x", "block_y",
                                    "block_yaw"]
    found = sorted(m.natural_frequency for m in modes(sys, oscillatory_only=True))
    sway = sway_frequency(H, K, SPREAD / 2, 1.0, M, IY)
    twist = twist_frequency(H, K, 2 * (SPREAD / 2) ** 2, M, IZ)
    assert sway > 1.15 * math.sqrt(9.81 / H) and twist > sway
    np.testing.assert_allclose(found, [sway, sway, twist], rtol=2e-3)


def test_analyze_command_on_a_multi_rope_block_in_wind():
    out = CliRunner().invoke(app, ["analyze", "shipyard_gantry_2rope", "--wind", "10@90",
                                   "--json"])
    assert out.exit_code == 0, out.output
    data = json.loads(out.output)
    assert data["equilibrium_sway_rad"][1] > 0.01       # blown along +y
    # sway x, sway y, twist, and the block rocking about the line of its two attachments
    # (its centre of mass 1 m below it: about sqrt(g / 1 m))
    wn = data["natural_frequencies_rad_s"]
    assert len(wn) == 4 and wn[-1] == pytest.approx(math.sqrt(9.81), rel=0.05)
    assert data["phase_margin_deg"] > 30


@pytest.mark.parametrize("name", ["shipyard_gantry_2rope", "shipyard_gantry_4rope"])
def test_equilibrium_in_wind_balances_the_drag(name):
    crane = load(name)
    eq = equilibrium(crane, (0.0, 12.0))
    drag = dynamics_for(crane).drag_forces(eq.q, np.zeros(crane.nv), eq.wind).sum(axis=0)
    # the trolley holds the block against the whole drag, the gantry holds nothing along x
    assert eq.u[list(crane.actuators).index("trolley")] == pytest.approx(-drag[1], rel=1e-6)
    assert eq.residual < 1e-10
