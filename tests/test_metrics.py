"""Closed-loop metrics: the quasi-static drag angle against the nonlinear equilibrium."""

from __future__ import annotations

import math

import pytest

from crane_pin.analysis import equilibrium
from crane_pin.model import load
from crane_pin.simulation.metrics import drag_equilibrium_gain


@pytest.mark.parametrize("speed, direction", [(8.0, 0.0), (15.0, 90.0), (22.0, 30.0)])
def test_quasi_static_angle_equals_the_solved_equilibrium(speed, direction):
    """``atan(k|w|w)`` (rigid-pendulum moment balance) against :func:`equilibrium`, which solves
    the full nonlinear model for zero acceleration; exact for a straight one-link rope."""
    crane = load("shipyard_gantry")
    k = drag_equilibrium_gain(crane)
    w = (speed * math.cos(math.radians(direction)), speed * math.sin(math.radians(direction)))
    eq = equilibrium(crane, wind=w)
    hook = eq.hook - crane.suspension_point(eq.q)
    # The drag on the still hook acts along the wind: the rope leans along it by θ, where
    # tan θ = k |w|² (the plane angles follow from the lean's direction).
    lean = math.atan2(math.hypot(hook[0], hook[1]), -hook[2])
    assert lean == pytest.approx(math.atan(k * speed**2), rel=1e-6)
