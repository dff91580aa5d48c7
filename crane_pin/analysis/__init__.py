"""Linear analysis of a crane from its Pinocchio model.

Equilibrium in steady wind (:func:`equilibrium`), Jacobian linearisation with force or
acceleration input (:func:`linearize`), zero-order-hold models (:func:`discretize`), transfer
functions, poles, zeros and modes (:mod:`~crane_pin.analysis.transfer`), an LQR baseline with its
margins (:mod:`~crane_pin.analysis.lqr`), the report (:func:`analyze`) and its figures
(:mod:`crane_pin.analysis.figures`, imported on demand since it loads matplotlib).
"""

from crane_pin.analysis.discrete import discretize
from crane_pin.analysis.driven import DrivenDynamics
from crane_pin.analysis.equilibrium import (
    Equilibrium,
    OperatingPoint,
    equilibrium,
    equilibrium_start,
)
from crane_pin.analysis.jacobians import DynamicsJacobians, dynamics_jacobians
from crane_pin.analysis.linearize import linearize
from crane_pin.analysis.lqr import (
    LQRDesign,
    Margins,
    closed_loop,
    design_lqr,
    loop_transfer,
    margins,
)
from crane_pin.analysis.outputs import available_outputs
from crane_pin.analysis.report import AnalysisReport, analyze
from crane_pin.analysis.transfer import (
    Mode,
    Resonance,
    channel,
    dc_gain,
    minimal,
    modes,
    resonance,
    transfer_function,
    zeros,
)

__all__ = [
    "AnalysisReport",
    "DrivenDynamics",
    "DynamicsJacobians",
    "Equilibrium",
    "LQRDesign",
    "Margins",
    "Mode",
    "OperatingPoint",
    "Resonance",
    "analyze",
    "available_outputs",
    "channel",
    "closed_loop",
    "dc_gain",
    "design_lqr",
    "discretize",
    "dynamics_jacobians",
    "equilibrium",
    "equilibrium_start",
    "linearize",
    "loop_transfer",
    "margins",
    "minimal",
    "modes",
    "resonance",
    "transfer_function",
    "zeros",
]
