"""Identification of crane friction from recorded runs (``crane-pin identify``)."""

from crane_pin.identify.friction import IdentificationResult, OutputError, identify_friction
from crane_pin.identify.parameters import PARAMETERS, UNITS, FrictionParameters

__all__ = ["PARAMETERS", "UNITS", "FrictionParameters", "IdentificationResult", "OutputError",
           "identify_friction"]
