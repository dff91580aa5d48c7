"""Parameter sweeps of closed-loop crane runs on dask, and the operability envelope.

``SweepSpec`` (the SWEEP.yaml design) → ``run_sweep`` (serial or ``dask.distributed``, one CSV
row per run, resumable) → ``operability_envelope`` (largest mean wind speed whose P95 peak sway
meets a tolerance, per controller and rope configuration) and ``operable_fraction`` (under a
Weibull wind climate). ``FastSimulator`` integrates open-loop runs in the compiled CasADi twin.
"""

from crane_pin.sweep.design import RUN_ID, SweepSpec, run_id
from crane_pin.sweep.envelope import (
    Envelope,
    operability_envelope,
    operable_fraction,
    plot_envelope,
)
from crane_pin.sweep.fastpath import FastSimulator
from crane_pin.sweep.results import ResultsFile, read_results
from crane_pin.sweep.runner import SweepReport, dask_client, run_sweep
from crane_pin.sweep.task import run_task

__all__ = ["RUN_ID", "Envelope", "FastSimulator", "ResultsFile", "SweepReport", "SweepSpec",
           "dask_client", "operability_envelope", "operable_fraction", "plot_envelope",
           "read_results", "run_id", "run_sweep", "run_task"]
