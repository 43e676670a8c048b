"""The native vector env's work around the step kernel, compiled: one pass each instead of ≈ 25 numpy calls.

:func:`check_actions` casts and checks the caller's actions into the kernel's buffer before the step. The kernel
writes the outputs it computes afresh (``Simulator.OUTPUTS``: measurement, reference, τ_env, reward, errors)
straight into the env's fresh info arrays. After it, :func:`flags` writes the episode bookkeeping (steps,
``terminated``, ``truncated``, rewards, the next step's resets) and :func:`fill_copies` the rest of the info
(state, τ, t, the reward terms, the sea state) and the float32 observation, into fresh arrays the env allocated (the
caller owns what a step returns: no later step writes into it). :func:`post` is the two in one call, for a step
that resets no row (:func:`fill_lent` the second after resets; :func:`post_obs` the bookkeeping and the observation
only); :func:`fill` copies every info array (the observation after a same-step autoreset). Each output equals, bit
for bit, the numpy expression it replaces (named in each docstring): copies, a float64 → float32 cast (round to
nearest, as ``astype``), ``k · dt`` with k converted to float64 first.

Nothing here allocates (the serial kernels' build: no reference counting); a call costs ≈ 60 ns per array
argument, which is why the outputs are few blocks (see :func:`fill`) rather than one array per info key.
"""

from __future__ import annotations

import numpy as np

from ._numba import called_row, inline_row, serial_kernel
from .core import CODE_NONFINITE, RT_EFFORT, RT_SMOOTH, RT_TERM, RT_TRACK

__all__ = [
    "INFO_ROWS",
    "ahead_rows",
    "check_actions",
    "fill",
    "fill_copies",
    "fill_lent",
    "fill_obs",
    "flags",
    "post",
    "post_obs",
]

# Rows of the (8, n) block of per-env scalars :func:`fill` writes: info["t"], the errors, the reward terms, and the
# step's rewards (returned beside the info, not in it).
IR_T, IR_EPOS, IR_XTE, IR_TRACK, IR_EFFORT, IR_SMOOTH, IR_TERM, IR_REWARD = range(8)
INFO_ROWS = 8


def _flat(x):
    """A C-contiguous array as a 1-D view (loops over it vectorise; 2-D index loops here did not, at half the
    speed)."""
    return x.reshape(x.size)


def _copy(src, dst):
    """``dst[:] = src`` (src C-contiguous, any shape; dst 1-D of its size). Indexed by the loop counter alone: an
    offset index (``dst[at + q]``) was not vectorised (numba's negative-index wrap on an index it cannot bound)."""
    s = _flat(src)
    for q in range(s.size):
        dst[q] = s[q]


def _column(a, j, dst):
    """``dst[:] = a[:, j]``."""
    for i in range(a.shape[0]):
        dst[i] = a[i, j]


def _check_actions(a, out):
    """``out[:] = a`` (C-contiguous float32 or float64 (n, k) into float64 (n, k)); whether every entry is finite.
    Values outside [-1, 1] are kept (the actuator clips them)."""
    src, dst = _flat(a), _flat(out)
    for q in range(dst.size):
        dst[q] = np.float64(src[q])
    bad = False
    for q in range(dst.size):
        x = dst[q]
        bad |= x - x != 0.0  # NaN for NaN and ±inf
    return not bad


def _flags(code, reward, steps, n_steps, pending, next_step, terminated, truncated, rewards):
    """One step's bookkeeping, as the numpy form ``steps += 1; terminated = code != 0; truncated = (steps >=
    n_steps) & ~terminated; rewards = reward.copy()`` and, for the ``pending`` rows (reset by the env right after
    this call: Gymnasium's next-step autoreset), reward 0, no flags and the step count 0. With ``next_step`` (the
    next-step autoreset mode) ``pending`` then becomes the rows the next step resets, ``terminated | truncated``
    (each row is read before it is written). Returns (rows terminated, rows terminated or truncated)."""
    n_term = 0
    n_done = 0
    for i in range(code.shape[0]):
        p = pending[i]
        s = 0 if p else steps[i] + 1
        te = code[i] != 0 and not p
        tr = s >= n_steps and not te and not p
        steps[i] = s
        terminated[i] = te
        truncated[i] = tr
        rewards[i] = 0.0 if p else reward[i]
        n_term += te
        n_done += te or tr
        if next_step:
            pending[i] = te or tr
    return n_term, n_done


def _fill(obs, state, meas, ref, tau, tau_env, epos, xte, terms, k, dt, sea_state, code, terminated, rewards,
          obs32, rows6, tau_out, tau_env_out, scalars, sea_out):  # fmt: skip
    """The float32 observation ``obs32 = obs.astype(float32)`` and the info arrays, each a copy: ``rows6`` (3, n, 6)
    = state, measurement, reference; ``tau_out``, ``tau_env_out``; ``scalars`` (:data:`INFO_ROWS`, n) = k·dt,
    position and cross-track error, the four reward terms and ``rewards``; ``sea_out`` the sea state. First, on a
    row that terminated with a non-finite state, the non-finite entries of ``tau_env`` are set to 0 in place
    (:func:`usv_gym.env.clear_nonfinite_force`). Every array C-contiguous."""
    _clear_nonfinite(terminated, code, tau_env)
    _fill_arrays(obs, state, meas, ref, tau, tau_env, epos, xte, terms, k, dt, sea_state, rewards, obs32, rows6,
                 tau_out, tau_env_out, scalars, sea_out)  # fmt: skip


def _clear_nonfinite(terminated, code, tau_env):
    """On a row that terminated with a non-finite state, the non-finite entries of ``tau_env`` set to 0 in place
    (:func:`usv_gym.env.clear_nonfinite_force`)."""
    for i in range(code.shape[0]):
        if terminated[i] and code[i] == CODE_NONFINITE:
            for j in range(3):
                x = tau_env[i, j]
                if not (x - x == 0.0):
                    tau_env[i, j] = 0.0


def _fill_arrays(obs, state, meas, ref, tau, tau_env, epos, xte, terms, k, dt, sea_state, rewards, obs32, rows6,
                 tau_out, tau_env_out, scalars, sea_out):  # fmt: skip
    """:func:`_fill` without the clearing of ``tau_env``."""
    n = obs.shape[0]
    _fill_copies(obs, state, tau, terms, k, dt, sea_state, obs32, rows6, tau_out, scalars, sea_out)
    out6 = _flat(rows6)
    m = 6 * n
    _copy(meas, out6[m : 2 * m])
    _copy(ref, out6[2 * m :])
    _copy(tau_env, _flat(tau_env_out))
    _copy(epos, scalars[IR_EPOS])
    _copy(xte, scalars[IR_XTE])
    _copy(rewards, scalars[IR_REWARD])


def _fill_copies(obs, state, tau, terms, k, dt, sea_state, obs32, rows6, tau_out, scalars, sea_out):
    """What a step that wrote its outputs into the env's fresh arrays (:meth:`usv_gym.core.Simulator.step` with
    ``out``: measurement, reference, τ_env, reward terms, reward, errors) still copies: the float32 observation,
    ``rows6[0]`` = state, ``tau_out``, the rows k·dt and the four reward terms of ``scalars``, and the sea state."""
    n = obs.shape[0]
    _fill_obs(obs, obs32)
    _copy(state, _flat(rows6)[: 6 * n])
    _copy(tau, _flat(tau_out))
    t = scalars[IR_T]
    for i in range(n):
        t[i] = np.float64(k[i]) * dt
    _column(terms, RT_TRACK, scalars[IR_TRACK])
    _column(terms, RT_EFFORT, scalars[IR_EFFORT])
    _column(terms, RT_SMOOTH, scalars[IR_SMOOTH])
    _column(terms, RT_TERM, scalars[IR_TERM])
    for i in range(n):
        sea_out[i] = sea_state[i]


def _fill_obs(obs, obs32):
    """``obs32 = obs.astype(float32)`` (C-contiguous; the step's observation without the info arrays)."""
    s, d = _flat(obs), _flat(obs32)
    for q in range(s.size):
        d[q] = np.float32(s[q])


def _post(code, reward, steps, n_steps, pending, next_step, terminated, truncated, obs, state, tau, tau_env, terms,
          k, dt, sea_state, obs32, rows6, tau_out, scalars, sea_out):  # fmt: skip
    """:func:`flags` then :func:`fill_copies`, in one call: a step that resets no row, whose kernel wrote its own
    outputs into the env's fresh arrays (``reward`` is ``scalars[IR_REWARD]``, the step's rewards; ``tau_env`` the
    info's, cleared in place as in :func:`_fill`)."""
    counts = _flags(code, reward, steps, n_steps, pending, next_step, terminated, truncated, reward)
    if counts[0]:
        _clear_nonfinite(terminated, code, tau_env)
    _fill_copies(obs, state, tau, terms, k, dt, sea_state, obs32, rows6, tau_out, scalars, sea_out)
    return counts


def _fill_lent(terminated, code, tau_env, obs, state, tau, terms, k, dt, sea_state, obs32, rows6, tau_out, scalars,
               sea_out):  # fmt: skip
    """:func:`_clear_nonfinite` then :func:`fill_copies` (a step whose kernel wrote its own outputs into the env's
    fresh arrays and which reset rows in between)."""
    _clear_nonfinite(terminated, code, tau_env)
    _fill_copies(obs, state, tau, terms, k, dt, sea_state, obs32, rows6, tau_out, scalars, sea_out)


def _post_obs(code, reward, steps, n_steps, pending, next_step, terminated, truncated, rewards, obs, obs32):
    """:func:`flags` then :func:`fill_obs`, in one call: a step that resets no row and builds its info otherwise
    (the gain-tuning env's, or none: ``step_info`` off)."""
    counts = _flags(code, reward, steps, n_steps, pending, next_step, terminated, truncated, rewards)
    _fill_obs(obs, obs32)
    return counts


# The leaves are inlined; the passes are compiled once each and called (LLVM may inline them back): a cold first
# step compiles ``post`` ≈ 0.5 s longer than with everything inlined, a later ``fill``/``flags`` ≈ 1 s less, and a
# call is ≈ 0.3 µs faster at N = 256.
_flat = inline_row(_flat)
_copy = inline_row(_copy)
_column = inline_row(_column)
_flags = called_row(_flags)
_fill_obs = called_row(_fill_obs)
_clear_nonfinite = called_row(_clear_nonfinite)
_fill_copies = called_row(_fill_copies)
_fill_arrays = called_row(_fill_arrays)
check_actions = serial_kernel(_check_actions)
flags = _flags
fill_obs = _fill_obs
fill_copies = _fill_copies
fill = serial_kernel(_fill)
post = serial_kernel(_post)
fill_lent = serial_kernel(_fill_lent)
post_obs = serial_kernel(_post_obs)


def post_numpy(code, reward, steps, n_steps, pending, next_step, terminated, truncated, obs, state, tau, tau_env,
               terms, k, dt, sea_state, obs32, rows6, tau_out, scalars, sea_out):  # fmt: skip
    """:func:`post` in numpy, bit for bit (the expressions its docstrings name): what the vector env runs while the
    compile-ahead helper is still compiling :func:`post` (a first step need not compile it, ≈ 2.5 s)."""
    np.add(steps, 1, out=steps)
    steps[pending] = 0
    np.not_equal(code, 0, out=terminated)
    terminated &= ~pending
    np.greater_equal(steps, n_steps, out=truncated)
    truncated &= ~terminated
    truncated &= ~pending
    reward[pending] = 0.0
    done = terminated | truncated
    counts = int(np.count_nonzero(terminated)), int(np.count_nonzero(done))
    if next_step:
        pending[:] = done
    for i in np.flatnonzero(terminated & (code == CODE_NONFINITE)):
        row = tau_env[i]
        row[~np.isfinite(row)] = 0.0
    np.copyto(obs32, obs, casting="same_kind")  # round to nearest, as astype
    rows6[0] = state
    tau_out[...] = tau
    np.multiply(k, dt, out=scalars[IR_T])  # k converted to float64 first
    scalars[IR_TRACK : IR_TERM + 1] = terms.T[[RT_TRACK, RT_EFFORT, RT_SMOOTH, RT_TERM]]
    sea_out[...] = sea_state
    return counts


def ahead_rows() -> list[tuple]:
    """(dispatcher, signature) of what a vector env's first step compiles here, typed as the env calls them, for
    :meth:`usv_gym.core.Simulator.compile_ahead`'s helper: ``post``'s called passes in the opposite order to the one
    ``post``'s typing reaches them (so that the helper and the env's own compile meet in the middle), ``post``, then
    the action check for float32 (the action space's dtype) and float64 actions."""
    from numba import typeof

    f1, f2, f3 = (typeof(np.empty((1,) * d)) for d in (1, 2, 3))
    b1, i8, i64 = (typeof(np.empty(1, dtype=t)) for t in (np.bool_, np.int8, np.int64))
    f32 = typeof(np.empty((1, 1), dtype=np.float32))
    n_steps, flag, dt = typeof(1), typeof(True), typeof(1.0)
    flags_sig = (i8, f1, i64, n_steps, b1, flag, b1, b1)
    copies = (f2, f2, f2, f2, i64, dt, i64, f32, f3, f2, f2, i64)  # _fill_copies's, from obs on
    return [
        (_fill_copies, copies),
        (_clear_nonfinite, (b1, i8, f2)),
        (_flags, flags_sig + (f1,)),
        (post, flags_sig + (f2,) * 4 + copies[3:]),
        (check_actions, (f32, f2)),
        (check_actions, (f2, f2)),
    ]
