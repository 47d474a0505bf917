"""CasADi functions called through their buffers: arguments and results in preallocated arrays.

Calling a CasADi function from Python converts every NumPy argument to a
``DM`` and every result back (about 20 µs per vector of a hundred entries:
a third of a FAPA NLP solve). Through :meth:`casadi.Function.buffer` the
function reads its arguments from, and writes its results to, arrays made
once; the solver and its statistics are the same.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np


class Buffered:
    """A CasADi function (an ``nlpsol`` or a plain function) with its own argument arrays.

    Not reentrant: one call at a time (FAPA's calls are sequential).
    """

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        self._buffer, self._trigger = fn.buffer()
        self._in = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._out = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self._defaults = [float(fn.default_in(i)) for i in range(fn.n_in())]
        # The stubs give the C++ signature (with a byte size); the Python binding
        # takes the size from the buffer.
        for i, a in enumerate(self._in):
            self._buffer.set_arg(i, a.data)  # type: ignore[call-arg]  # see above
        for i, a in enumerate(self._out):
            self._buffer.set_res(i, a.data)  # type: ignore[call-arg]  # see above
        self._names_in = {name: i for i, name in enumerate(fn.name_in())}
        self._names_out = fn.name_out()

    def __call__(self, **args: np.ndarray) -> dict[str, np.ndarray]:
        """Evaluate with named arguments (the others at their defaults); copies of the results.

        Raises:
            RuntimeError: an error inside the function.
        """
        unknown = set(args) - set(self._names_in)
        if unknown:
            raise KeyError(f"unknown arguments {sorted(unknown)}; valid: {sorted(self._names_in)}")
        for name, i in self._names_in.items():
            if name in args:
                self._in[i][:] = np.ravel(args[name])
            else:
                self._in[i].fill(self._defaults[i])
        self._trigger()
        return {name: self._out[i].copy() for i, name in enumerate(self._names_out)}

    def call(self, *args: np.ndarray) -> list[np.ndarray]:
        """Evaluate with every argument in order; copies of the results."""
        for a, v in zip(self._in, args, strict=True):
            a[:] = np.ravel(v)
        self._trigger()
        return [a.copy() for a in self._out]

    def stats(self) -> dict[str, Any]:
        """The statistics of the last call (of an ``nlpsol``: its return status, iterations)."""
        return dict(self._buffer.stats())
