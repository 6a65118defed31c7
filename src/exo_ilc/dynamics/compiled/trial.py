"""The compiled closed-loop trial: RK4 over the stage kernels, one trial or a batch in parallel.

One whole trial of the nonlinear closed loop (the compiled engine of
:class:`~exo_ilc.sim.nonlinear.NonlinearPlant`): PD feedback, computed torque from a nominal
model re-evaluated at every RK4 stage, saturation, a patient's voluntary torque, zero-order
hold of ``u`` and ``eta``, the state bound -- and a batch of such trials run in parallel over
the cores (the kernel releases the GIL; one Python thread per core,
:mod:`exo_ilc.dynamics.compiled.threads`). Serial chains of three revolute joints take the
register-resident fast path (:mod:`exo_ilc.dynamics.compiled.serial3r`); the generic kernels
(:mod:`exo_ilc.dynamics.compiled.generic`) stay its reference (``fast=False``).

The driver (:func:`_rk4`) is numba code into which the stage kernel is inlined, so it lives
beside the kernels; what the plant adds (the reference, the gains, the error it raises) stays
in the sim layer. The models are prepared for the kernel (canonical packing, the ``shared``
flags) once per set of models, memoized on their bytes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from exo_ilc.dynamics.compiled.cache import STAMP
from exo_ilc.dynamics.compiled.generic import stage as generic_stage
from exo_ilc.dynamics.compiled.generic import workspace as generic_workspace
from exo_ilc.dynamics.compiled.packing import is_serial_3r, same_geometry
from exo_ilc.dynamics.compiled.serial3r import pack3
from exo_ilc.dynamics.compiled.serial3r import stage as serial3r_stage
from exo_ilc.dynamics.compiled.threads import spread

__all__ = ["trial", "trial_batch", "trial_counted"]


@njit(cache=True, inline="always")
def _rk4(stage, models, ws, W, kp, kv, eta, tau_p, lim, q0, qd0, h, max_q, max_qd, out, buf):
    """One trial (RK4, u, eta and tau_p held over a step, the stage evaluated at one site).

    ``models`` = (Fn, Gn, Fp, Gp, shared), ``out`` = (Q, QD, QDD, U, V, S), ``buf`` the
    driver's work arrays (fewer than 30 arguments: CPython passes more as ``*args``, which
    numba cannot inline). Returns (-1 or the first sample whose state is out of bounds /
    non-finite, the number of samples at which some torque was clipped).
    """
    Fn, Gn, Fp, Gp, shared = models
    Q, QD, QDD, U, V, S = out
    q, qd, u, v, qs, qds, sat, acc = buf
    N, n = W.shape
    h2 = h / 2
    h6 = h / 6
    hh6 = h * h / 6
    c3 = h * h2 / 2
    c4 = h * h2
    nsat = 0
    for j in range(n):
        q[j] = q0[j]
        qd[j] = qd0[j]
        if not (abs(q[j]) <= max_q and abs(qd[j]) <= max_qd):
            return 0, nsat
    for k in range(N):
        for j in range(n):
            u[j] = W[k, j] - kp[j] * q[j] - kv[j] * qd[j]
        for i in range(4):
            # Stage states of the classical RK4 on (q, qd) with qdd = acc[i].
            for j in range(n):
                if i == 0:
                    qs[j] = q[j]
                    qds[j] = qd[j]
                elif i == 1:
                    qds[j] = qd[j] + h2 * acc[0, j]
                    qs[j] = q[j] + h2 * qd[j]
                elif i == 2:
                    qds[j] = qd[j] + h2 * acc[1, j]
                    qs[j] = (q[j] + h2 * qd[j]) + c3 * acc[0, j]
                else:
                    qds[j] = qd[j] + h * acc[2, j]
                    qs[j] = (q[j] + h * qd[j]) + c4 * acc[1, j]
            stage(Fn, Gn, Fp, Gp, shared, ws, qs, qds, u, lim, tau_p, eta, k, v, acc[i], sat)
            if i == 0:
                clipped = False
                for j in range(n):
                    Q[k, j] = q[j]
                    QD[k, j] = qd[j]
                    QDD[k, j] = acc[0, j]
                    U[k, j] = u[j]
                    V[k, j] = v[j]
                    S[k, j] = sat[j]
                    clipped |= sat[j]
                nsat += clipped
                if k == N - 1:
                    return -1, nsat
        ok = True
        for j in range(n):
            q[j] = q[j] + h * qd[j] + hh6 * (acc[0, j] + acc[1, j] + acc[2, j])
            qd[j] = qd[j] + h6 * (acc[0, j] + 2.0 * (acc[1, j] + acc[2, j]) + acc[3, j])
            if not (abs(q[j]) <= max_q and abs(qd[j]) <= max_qd):  # also catches NaN
                ok = False
        if not ok:
            return k + 1, nsat
    return -1, nsat


@njit(cache=True, inline="always")
def _buffers(n):
    return (
        np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n),
        np.empty(n, dtype=np.bool_), np.empty((4, n)),
    )  # fmt: skip


def _cached_kernels(stamp):
    """The cached trial kernels, closing over the package's source stamp."""

    @njit(cache=True, nogil=True)
    def trials_fast(
        Fn, Gn, Fp, Gp, shared, W, kp, kv, eta, tau_p, lim, q0, qd0, h, max_q, max_qd,
        Q, QD, QDD, U, V, S, bad, nsat, start, step,
    ):  # fmt: skip
        """Trials start, start + step, ... of a batch, 3-R fast path (Fn, Fp from :func:`pack3`).

        The GIL is released: threads share the batch. Per trial ``bad[s]`` is -1 or the first
        sample out of bounds / non-finite, ``nsat[s]`` the samples with a clipped torque.
        """
        _ = stamp  # part of numba's cache key (exo_ilc.dynamics.compiled.cache)
        buf = _buffers(W.shape[2])
        ws = (0.0,)
        for s in range(start, W.shape[0], step):
            bad[s], nsat[s] = _rk4(
                serial3r_stage, (Fn[s], Gn[s], Fp[s], Gp[s], shared[s]), ws, W[s], kp[s], kv[s],
                eta[s], tau_p[s], lim[s], q0[s], qd0[s], h, max_q, max_qd,
                (Q[s], QD[s], QDD[s], U[s], V[s], S[s]), buf,
            )  # fmt: skip

    @njit(cache=True, nogil=True)
    def trials_generic(
        Fn, Gn, Fp, Gp, shared, W, kp, kv, eta, tau_p, lim, q0, qd0, h, max_q, max_qd,
        Q, QD, QDD, U, V, S, bad, nsat, start, step,
    ):  # fmt: skip
        """As :func:`_trials_fast` with the generic kernels (any chain, packed models)."""
        _ = stamp  # part of numba's cache key (exo_ilc.dynamics.compiled.cache)
        n = W.shape[2]
        buf = _buffers(n)
        ws = generic_workspace(n)
        for s in range(start, W.shape[0], step):
            bad[s], nsat[s] = _rk4(
                generic_stage, (Fn[s], Gn[s], Fp[s], Gp[s], shared[s]), ws, W[s], kp[s], kv[s],
                eta[s], tau_p[s], lim[s], q0[s], qd0[s], h, max_q, max_qd,
                (Q[s], QD[s], QDD[s], U[s], V[s], S[s]), buf,
            )  # fmt: skip

    return trials_fast, trials_generic


_trials_fast, _trials_generic = _cached_kernels(STAMP)


_PACK3_CACHE: dict = {}


def _pack3_cached(F: np.ndarray) -> np.ndarray:
    """:func:`pack3` of one packed model (n, NCOL), memoized on its bytes.

    A plant's models are canonicalized once, not per trial.
    """
    key = F.tobytes()
    P = _PACK3_CACHE.get(key)
    if P is None:
        if len(_PACK3_CACHE) > 256:
            _PACK3_CACHE.clear()
        P = _PACK3_CACHE[key] = pack3(F)
    return P


_PREPARED: dict = {}


def _prepare(Fn, Gn, Fp, Gp, fast: bool):
    """The kernel, the models in its form and the per-trial ``shared`` flags of a batch.

    Memoized on the models' bytes: a plant running trial after trial on the same models
    pays one dictionary look-up, not the checks and the canonical packing.
    """
    key = (Fn.tobytes(), Gn.tobytes(), Fp.tobytes(), Gp.tobytes(), Fn.shape, fast)
    out = _PREPARED.get(key)
    if out is not None:
        return out
    B = Fn.shape[0]
    shared = np.array(
        [same_geometry(Fn[s], Fp[s]) and np.array_equal(Gn[s], Gp[s]) for s in range(B)]
    )
    if fast and is_serial_3r(Fn) and is_serial_3r(Fp):
        kernel = _trials_fast
        Pn = np.stack([_pack3_cached(F) for F in Fn])
        Pp = np.stack([_pack3_cached(F) for F in Fp])
    else:
        kernel, Pn, Pp = _trials_generic, Fn, Fp
    if len(_PREPARED) > 64:
        _PREPARED.clear()
    out = _PREPARED[key] = (kernel, Pn, Pp, shared)
    return out


_ZEROS: dict = {}


def _zeros(shape) -> np.ndarray:
    """A shared zero array (read by the kernels only): the absent patient torque."""
    z = _ZEROS.get(shape)
    if z is None:
        if len(_ZEROS) > 8:
            _ZEROS.clear()
        z = _ZEROS[shape] = np.zeros(shape)
    return z


def _arr(x, shape) -> np.ndarray:
    """x as a C-contiguous, writable float64 array of ``shape``, copied only if needed.

    A read-only input (np.broadcast_to) would compile a second specialization of the trial
    kernel, so read-only arrays are copied.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.shape != shape:
        x = x.reshape(shape) if x.size == math.prod(shape) else np.broadcast_to(x, shape)
    if not (x.flags.c_contiguous and x.flags.writeable):
        x = np.array(x, order="C")
    return x


def trial(
    nominal, patient, w, kp, kv, eta, tau_patient, limit, q0, qd0, dt, max_q, max_qd, fast=True
):
    """One compiled trial of the nonlinear closed loop (the compiled engine's core).

    At sample k: ``u = w[k] - Kp q - Kv qd`` with ``w[k] = u_ff[k] + Kp q_d[k] + Kv qd_d[k]``;
    ``v = clip(A_nom(q) u + n_nom(q, qd))`` (eq. 9, clipped at ``limit``);
    ``qdd = A_pat(q)^-1 (v + tau_patient[k] - n_pat(q, qd)) + eta[k]``; RK4 over
    ``[t_k, t_k + dt)`` with u, eta and tau_patient held and v re-evaluated at every stage.

    Parameters
    ----------
    nominal, patient : (F, G)
        Packed models (:func:`pack_model`) of the controller's model and of the plant.
    w, eta, tau_patient : (N, n) arrays
    kp, kv : (n,) arrays
    limit : (n,) array or None
        Effort limits; None: no clipping.
    q0, qd0 : (n,) arrays
    dt, max_q, max_qd : float
    fast : bool
        As in :func:`trial_batch`.

    Returns
    -------
    q, qd, qdd, u, v : (N, n) arrays
        ``qdd`` is the acceleration of the first RK4 stage, ``v`` the robot's torque.
    saturated : (N, n) bool array
        Where v was clipped (first stage).
    bad : int
        -1, or the first sample whose state left the bound or turned non-finite (the
        outputs are filled up to the sample before).
    """
    return trial_counted(
        nominal, patient, w, kp, kv, eta, tau_patient, limit, q0, qd0, dt, max_q, max_qd, fast
    )[:7]


def trial_counted(
    nominal, patient, w, kp, kv, eta, tau_patient, limit, q0, qd0, dt, max_q, max_qd, fast=True
):
    """:func:`trial` plus the number of samples with a clipped torque (the plant's path).

    Parameters
    ----------
    nominal, patient, w, kp, kv, eta, tau_patient, limit, q0, qd0, dt, max_q, max_qd, fast
        As in :func:`trial`.

    Returns
    -------
    tuple
        The outputs of :func:`trial`, then the number of samples with a clipped torque.
    """
    out = trial_batch(
        (nominal[0][None], nominal[1][None]),
        (patient[0][None], patient[1][None]),
        w[None], kp, kv, eta, tau_patient, limit, q0, qd0, dt, max_q, max_qd,
        parallel=False, fast=fast,
    )  # fmt: skip
    return tuple(x[0] for x in out)


def trial_batch(
    nominal,
    patient,
    w,
    kp,
    kv,
    eta,
    tau_patient,
    limit,
    q0,
    qd0,
    dt,
    max_q,
    max_qd,
    parallel=True,
    fast=True,
):
    """B compiled trials in one call, in parallel over B (different patients and/or inputs).

    Parameters
    ----------
    nominal, patient : (F, G) with shapes (B, n, NCOL), (B, 3)
        Packed models per trial (:func:`stack_models`).
    w : (B, N, n) array
        As in :func:`trial`.
    eta, tau_patient : (B, N, n) or (N, n) arrays
        As in :func:`trial` (one array for every trial, or one per trial); ``tau_patient``
        may be None (zero).
    kp, kv, limit, q0, qd0 : (B, n) or (n,) arrays
        ``limit`` None: no clipping in any trial.
    dt, max_q, max_qd : float
    parallel : bool
        Spread the trials over the cores (threads running the ``nogil`` kernel, trials
        interleaved); False runs them in this thread.
    fast : bool
        Use the fast path for serial chains of three revolute joints (register-resident,
        canonical joint frames, :func:`_stage3`) when every model is one; False forces the
        generic kernels (the reference the fast path is tested against). The two are
        separate compiled kernels: a run compiles only the one it uses.

    Returns
    -------
    q, qd, qdd, u, v : (B, N, n) arrays
    saturated : (B, N, n) bool array
    bad : (B,) int array
        Per trial as in :func:`trial`.
    saturated_samples : (B,) int array
        Per trial, the samples at which some torque was clipped.
    """
    W = _arr(w, np.shape(w))
    B, N, n = W.shape
    lim = np.full((B, n), -1.0) if limit is None else _arr(limit, (B, n))
    tp = _zeros((B, N, n)) if tau_patient is None else _arr(tau_patient, (B, N, n))
    Fn, Gn, Fp, Gp = (_arr(x, np.shape(x)) for x in (*nominal, *patient))
    kargs = [_arr(x, (B, n)) for x in (kp, kv)] + [_arr(eta, (B, N, n)), tp, lim]
    x0 = [_arr(x, (B, n)) for x in (q0, qd0)]
    Q, QD, QDD, U, V = (np.empty((B, N, n)) for _ in range(5))
    S = np.empty((B, N, n), dtype=np.bool_)
    bad = np.full(B, -1, dtype=np.int64)
    nsat = np.zeros(B, dtype=np.int64)
    kernel, Fn, Fp, shared = _prepare(Fn, Gn, Fp, Gp, bool(fast))
    args = (Fn, Gn, Fp, Gp, shared, W, *kargs, *x0, float(dt), float(max_q), float(max_qd),
            Q, QD, QDD, U, V, S, bad, nsat)  # fmt: skip
    spread(kernel, args, B, parallel, dynamic=True)
    for s in np.flatnonzero(bad >= 0):  # a trial that stopped: zeros after its last sample
        for x in (Q, QD, QDD, U, V, S):
            x[s, bad[s] :] = 0
    return Q, QD, QDD, U, V, S, bad, nsat
