"""numba compile options in one place: every kernel of the project is built through these helpers.

Five kinds of build, all cached on disk and with numpy's error model (division by zero gives inf/NaN
rather than raising, as the physics expects):

* :func:`inline_row` — a row function (one vessel, index ``i``) inlined into the kernels that call it;
* :func:`serial_kernel` — a batch kernel for small batches, compiled without numba's reference counting
  (``_nrt=False``, a private numba option: the kernels allocate nothing, and the atomic incref/decref
  pairs that the refcount pruner leaves around every inlined helper's array arguments cost ~45 % of a
  calm-water step, see :mod:`usv_gym.core`);
* :func:`parallel_kernel` — the threaded build of the same source for large batches (its outlined loop
  body sees the arrays without reference counts, so it needs no private option);
* :func:`compiled` — a plain compiled function, called (not inlined) from kernels or from Python, with
  numba's reference counting (it may allocate);
* :func:`called_row` — a separately compiled (called, not inlined) build of a row function, for fused
  kernels that would take minutes to compile fully inlined.

:func:`python_body` is a compiled function's plain-Python original (to evaluate the same equation from
Python without a compiled call). :func:`renamed` gives a function's code another name (and other
globals), so each variant compiles and caches under its own name.
"""

from __future__ import annotations

import types

from numba import njit

__all__ = ["called_row", "compiled", "inline_row", "parallel_kernel", "python_body", "renamed", "serial_kernel"]

_COMMON = {"cache": True, "error_model": "numpy"}


def renamed(fn, suffix: str, **bind):
    """The same code under another name (and with the globals in ``bind`` replaced), so that numba
    compiles and caches each variant separately."""
    g = {**fn.__globals__, **bind} if bind else fn.__globals__
    h = types.FunctionType(fn.__code__, g, fn.__name__ + suffix, fn.__defaults__, fn.__closure__)
    h.__qualname__ = fn.__qualname__ + suffix
    return h


def python_body(fn):
    """The plain-Python function a numba dispatcher was built from (the function itself when numba is
    disabled with ``NUMBA_DISABLE_JIT=1``, where the decorators return it unchanged)."""
    return getattr(fn, "py_func", fn)


def inline_row(fn):
    """A row function compiled to be inlined (at numba's IR level) into every kernel that calls it."""
    return njit(inline="always", **_COMMON)(fn)


def compiled(fn):
    """A plain compiled function (called, not inlined), with reference counting: it may allocate."""
    return njit(**_COMMON)(fn)


def serial_kernel(fn):
    """The serial batch build: no reference counting (the kernels allocate nothing)."""
    return njit(_nrt=False, **_COMMON)(fn)


def parallel_kernel(fn):
    """The threaded batch build (``prange`` loops run on numba's thread pool)."""
    return njit(parallel=True, **_COMMON)(fn)


def called_row(fn):
    """A separately compiled, called (not inlined) row function, without reference counting."""
    return njit(_nrt=False, **_COMMON)(fn)
