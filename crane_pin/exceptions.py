"""Exceptions raised by crane-pin.

Every error a user can trigger with bad input derives from :class:`CranePinError`, so the CLI can
turn it into a one-line message and exit code 2 instead of a traceback. Messages name the file,
field and value that are wrong.
"""


class CranePinError(Exception):
    """Base class of every crane-pin error caused by input the user can fix."""


class DescriptionError(CranePinError, ValueError):
    """A crane description (YAML spec or URDF) is malformed or physically impossible."""


class RoleError(CranePinError, KeyError):
    """A role (gantry, trolley, hoist, hook, rope joints) cannot be found in a URDF."""

    def __str__(self) -> str:  # KeyError would quote the whole message otherwise
        return str(self.args[0]) if self.args else ""


class WindSpecError(CranePinError, ValueError):
    """A wind specification string or wind file is invalid."""


class SimulationError(CranePinError, ValueError):
    """Invalid simulation settings or initial state (non-finite values, dt <= 0, ...)."""


class TrajectoryError(CranePinError, ValueError):
    """A trajectory file cannot be read or does not match the crane."""


class AnalysisError(CranePinError, ValueError):
    """Linear analysis failed: no equilibrium, unknown output name, bad sample time, ..."""


class SymbolicError(CranePinError, ValueError):
    """The CasADi twin cannot be built (e.g. an unsupported joint type)."""


class ControllerError(CranePinError, ValueError):
    """A controller is configured inconsistently."""


class SweepError(CranePinError, ValueError):
    """A sweep file, a run's parameters or a results table is invalid."""


class IdentificationError(CranePinError, ValueError):
    """Parameter identification cannot run: unknown parameter, unusable record, no convergence."""


class SensorError(CranePinError, ValueError):
    """A sensor set (``--sensors`` preset or YAML file) is invalid: unknown field, bad value."""


class AssemblyError(SimulationError):
    """The start of a closed-loop (multi-rope) crane cannot be put on its loop constraints."""


class MissingExtraError(CranePinError, ImportError):
    """A command needs an optional extra that is not installed (``pip install 'crane-pin[X]'``)."""


class OutputError(CranePinError, OSError):
    """An output file cannot be written (full disk, no permission, file too large, ...)."""


class DriveLimitWarning(UserWarning):
    """A computed operating point needs more motor force than an axis's drive limit (URDF
    ``<limit effort>``): the crane cannot hold it, a closed loop there saturates and drifts."""
