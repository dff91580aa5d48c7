"""crane_pin.simulation.winds: the wind along a run, and the memory estimate made before it."""

from __future__ import annotations

from crane_pin import load
from crane_pin.simulation import winds
from crane_pin.wind import parse_wind_spec


def test_memory_estimate_is_not_reused_for_another_crane_at_the_same_id(monkeypatch):
    """The estimates are cached per field and crane; a crane collected and another one built
    at the same address must get its own estimate, not the first one's."""
    field = parse_wind_spec("kaimal:12:ti=0.15:seed=1:duration=120")
    calls = []
    lattice_bytes = type(field).lattice_bytes

    def counted(self, points):
        calls.append(len(points))
        return lattice_bytes(self, points)

    monkeypatch.setattr(type(field), "lattice_bytes", counted)
    monkeypatch.setattr(winds, "id", lambda obj: 1, raising=False)  # every object at one id
    first, second = load("shipyard_gantry"), load("shipyard_gantry")
    size = winds.check_wind_memory(first, field, first.q0, 30.0)
    assert winds.check_wind_memory(first, field, first.q0, 30.0) == size and len(calls) == 1
    assert winds.check_wind_memory(second, field, second.q0, 30.0) == size
    assert len(calls) == 2  # estimated again for the other crane
