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

:func:`stack_array` gives compiled code a float64 work array on its own stack (no allocation); :func:`prefetch` asks
the CPU for a line of an array ahead of its use.
:func:`python_body` is a compiled function's plain-Python original (to evaluate the same equation from
Python without a compiled call). :func:`renamed` gives a function's code another name (and other
globals), so each variant compiles and caches under its own name.
"""

from __future__ import annotations

import types

import numpy as np
from llvmlite import ir
from numba import config, njit
from numba import types as nbtypes
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = [
    "called_row",
    "compiled",
    "inline_row",
    "parallel_kernel",
    "prefetch",
    "python_body",
    "renamed",
    "serial_kernel",
    "stack_array",
]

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


def stack_array(n: int):
    """A function of no arguments that returns a float64 work array of ``n`` entries (a pointer, read and written as
    ``a[k]``; no bounds check), uninitialised, on the stack of
    the compiled function that calls it (one ``alloca`` in its entry block: no allocation, no reference count; valid
    until that function returns). LLVM knows that such an array aliases none of the function's array arguments, so
    a loop that reads them and writes it can be vectorised (a loop writing into an argument it also reads is not).
    With numba disabled (``NUMBA_DISABLE_JIT=1``) it returns ``np.empty(n)``."""
    n = int(n)
    if config.DISABLE_JIT:
        return lambda: np.empty(n)

    @intrinsic
    def _alloca(typingctx):
        def codegen(context, builder, signature, args):
            return cgutils.alloca_once(builder, context.get_value_type(nbtypes.float64), size=n)

        return nbtypes.CPointer(nbtypes.float64)(), codegen

    def buffer():
        return _alloca()  # a pointer, indexed like the array (an array object could not be returned without NRT)

    return njit(inline="always", error_model="numpy")(buffer)


def _no_prefetch(a, i, col):
    return None


if config.DISABLE_JIT:
    prefetch = _no_prefetch
else:

    @intrinsic
    def prefetch(typingctx, a, i, col):
        """``prefetch(a, i, col)`` in compiled code: ask the CPU to bring the 64-byte line holding ``a[i, col]`` (a
        2-D array) into its caches ahead of use (``llvm.prefetch``, for reading, high locality). A hint only: no
        value changes, and a prefetch never faults, so (i, col) need not be inside the array. With numba disabled
        (``NUMBA_DISABLE_JIT=1``), a function that does nothing."""
        if not (isinstance(a, nbtypes.Array) and a.ndim == 2):
            return None

        def codegen(context, builder, signature, args):
            aty = signature.args[0]
            ary = context.make_array(aty)(context, builder, args[0])
            stride = cgutils.unpack_tuple(builder, ary.strides, 2)
            i64 = ir.IntType(64)
            ri = context.cast(builder, args[1], signature.args[1], nbtypes.int64)
            ci = context.cast(builder, args[2], signature.args[2], nbtypes.int64)
            off = builder.add(builder.mul(ri, stride[0]), builder.mul(ci, stride[1]))
            i8p = ir.IntType(8).as_pointer()
            addr = builder.inttoptr(builder.add(builder.ptrtoint(ary.data, i64), off), i8p)
            i32 = ir.IntType(32)
            fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
            fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
            builder.call(fn, [addr, ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
            return context.get_dummy_value()

        return nbtypes.void(a, i, col), codegen
