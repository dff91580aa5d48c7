"""A CasADi Function called through preallocated numpy arrays.

A call of a :class:`casadi.Function` from Python with numpy arguments converts every argument and
result (40–200 µs); through ``Function.buffer()`` the function reads and writes fixed numpy
arrays in place (a few µs), which the simulator's compiled engine and the Pinocchio derivatives
call at every step or stage.
"""

from __future__ import annotations

import logging

import casadi as ca
import numpy as np

from crane_pin.exceptions import SimulationError, SymbolicError

log = logging.getLogger("crane_pin.symbolic.buffered")


class BufferedFunction:
    """``f`` called on :attr:`args`, writing :attr:`res` (one float64 array per input and
    output, of its number of nonzeros), compiled with gcc (cached on disk) with the flags
    ``compile`` if given and a compiler is found (else evaluated uncompiled, logged).

    Examples
    --------
    >>> x = ca.SX.sym("x", 2)
    >>> f = BufferedFunction(ca.Function("f", [x], [2 * x]))
    >>> f.args[0][:] = [1.0, 3.0]
    >>> f()
    >>> f.res[0].tolist()
    [2.0, 6.0]
    """

    def __init__(self, f: ca.Function, compile: tuple[str, ...] | None = None) -> None:
        if compile:
            from crane_pin.symbolic.codegen import compile_function

            try:
                f = compile_function(f, flags=compile)
            except SymbolicError as exc:
                log.warning("%s uncompiled: %s", f.name(), exc)
        self.f = f
        self._buffer, self._call = f.buffer()
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self.args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self._buffer.set_res(i, memoryview(r))

    def bind_result(self, i: int, array: np.ndarray) -> None:
        """Write output ``i`` into ``array`` (contiguous, of its size) instead of
        :attr:`res` ``[i]``, which then becomes that array."""
        self._buffer.set_res(i, memoryview(array))
        self.res[i] = array

    def __call__(self) -> None:
        self._call()
        if self._buffer.ret() != 0:  # as a plain call would: CasADi raises on a failed one
            raise SimulationError(f"evaluation of '{self.f.name()}' failed")

    def __repr__(self) -> str:
        return f"BufferedFunction({self.f.name()!r}, {self.f.n_in()} in, {self.f.n_out()} out)"
