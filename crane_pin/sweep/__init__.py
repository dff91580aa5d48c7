"""Parameter sweeps of closed-loop crane runs on dask, and the operability envelope.

``SweepSpec`` (the SWEEP.yaml design) → ``run_sweep`` (serial or ``dask.distributed``, one row
per run in CSV or Parquet, resumable) → ``operability_envelope`` (largest mean wind speed whose
P95 peak sway meets a tolerance, per controller and rope configuration) and
``operable_fraction`` (under a Weibull wind climate). ``FastSimulator`` integrates open-loop
runs in the compiled CasADi twin.
"""

from importlib import import_module

#: Public name → defining module, loaded on first use (PEP 562): the envelope needs pandas and
#: the fast path CasADi, which ``crane-pin sweep --help`` and a serial sweep do not.
_LAZY = {
    "RUN_ID": "design", "SweepSpec": "design", "run_id": "design",
    "Envelope": "envelope", "operability_envelope": "envelope",
    "operable_fraction": "envelope", "plot_envelope": "envelope",
    "FastSimulator": "fastpath", "ResultsFile": "results", "read_results": "results",
    "SweepReport": "runner", "dask_client": "runner", "run_sweep": "runner",
    "run_task": "task",
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(f"crane_pin.sweep.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'crane_pin.sweep' has no attribute {name!r}")


__all__ = ["RUN_ID", "Envelope", "FastSimulator", "ResultsFile", "SweepReport", "SweepSpec",
           "dask_client", "operability_envelope", "operable_fraction", "plot_envelope",
           "read_results", "run_id", "run_sweep", "run_task"]
