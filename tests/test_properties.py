"""Property-based checks (hypothesis) of invariants that must hold for any input."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from crane_pin.description import AxisSpec, CraneSpec, HookSpec, RopeSpec, to_urdf
from crane_pin.dynamics import CraneDynamics, drag_force
from crane_pin.model import load_urdf_string

finite = st.floats(-50.0, 50.0, allow_nan=False)


@settings(derandomize=True)  # the same examples in every run: CI must not be a lottery
@given(cda=st.floats(0.0, 100.0), u=st.tuples(finite, finite, finite),
       scale=st.floats(0.1, 10.0))
def test_drag_points_along_the_relative_air_velocity_and_scales_quadratically(cda, u, scale):
    u = np.array(u)
    f = drag_force(cda, u)
    assert np.dot(f, u) >= 0.0
    np.testing.assert_allclose(np.cross(f, u), 0.0, atol=1e-6 * (1 + np.linalg.norm(f)))
    np.testing.assert_allclose(drag_force(cda, scale * u), scale**2 * f, rtol=1e-9, atol=1e-9)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(length=st.floats(2.0, 40.0), links=st.integers(1, 4), hook=st.floats(10.0, 5e4),
       rope=st.floats(0.1, 30.0))
def test_any_spec_hangs_still_in_still_air(length, links, hook, rope):
    """Any valid spec gives a URDF whose rest state is an equilibrium, with the hook exactly a
    rope length below the suspension point."""
    spec = CraneSpec(
        name="prop", height=length + 5.0,
        gantry=AxisSpec(mass=1e4, lower=-10, upper=10, force_limit=1e5, speed_limit=1.0),
        trolley=AxisSpec(mass=1e3, lower=-5, upper=5, force_limit=1e4, speed_limit=1.0),
        rope=RopeSpec(length=length, n_links=links, mass_per_length=rope, diameter=0.05),
        hook=HookSpec(mass=hook, cda=1.0))
    crane = load_urdf_string(to_urdf(spec), "prop")
    assert np.isclose(crane.rope_length(crane.q0), length, rtol=1e-12)
    a = CraneDynamics(crane).acceleration(crane.q0, np.zeros(crane.nv), np.zeros(2))
    np.testing.assert_allclose(a, 0.0, atol=1e-9)


def test_massless_multi_link_rope_is_rejected():
    """Found by the property test above: three massless links under a rigid hook leave the
    mass matrix singular (ABA gave NaN), so the spec refuses it, naming the field."""
    import pytest

    from crane_pin.exceptions import DescriptionError

    with pytest.raises(DescriptionError, match="n_links=3 needs mass_per_length > 0"):
        RopeSpec(length=2.0, n_links=3, mass_per_length=0.0).validate("spec")
