"""Optional extras: the core install simulates, analyses, controls and views; ``[sweep]`` adds
dask.distributed, pandas, pyarrow and bokeh (the dask dashboard) for sweeps and envelopes."""

from __future__ import annotations

from importlib.util import find_spec

from crane_pin.exceptions import MissingExtraError

#: Extra → the top-level modules it installs.
EXTRAS = {"sweep": ("distributed", "pandas", "pyarrow", "bokeh")}


def require_extra(extra: str, what: str, modules: tuple[str, ...] | None = None) -> None:
    """Raise :class:`MissingExtraError` naming the extra to install if a module of it is missing.

    Parameters
    ----------
    extra : str
        Name of the extra (a key of :data:`EXTRAS`).
    what : str
        What needs it, for the message (``"crane-pin sweep"``).
    modules : tuple of str, optional
        The modules actually needed (default: all of the extra's).
    """
    missing = [m for m in (modules or EXTRAS[extra]) if find_spec(m) is None]
    if missing:
        raise MissingExtraError(f"{what} needs the [{extra}] extra (missing: "
                                f"{', '.join(missing)}): pip install 'crane-pin[{extra}]'")
