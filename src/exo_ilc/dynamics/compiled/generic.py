"""Generic compiled rigid-body kernels: any fixed-base chain of revolute and prismatic joints.

Serial chains and trees with one degree of freedom per joint, in scalar loops over
preallocated buffers, with no NumPy temporaries:

* world-frame forward kinematics (joint frames, axes ``e_k``, mass centres ``r_Ci`` and
  world inertias ``J_i``, as in the Rodrigues approach, eq. 3-4);
* the joint-space inertia matrix ``A(q)`` from the quasi-base vectors ``T_a(i)`` and
  ``Omega_a(i)`` (eq. 2): ``A_ab = sum_i m_i T_a(i).T_b(i) + Omega_a(i).J_i Omega_b(i)``;
* recursive Newton-Euler inverse dynamics ``tau = A(q) qdd + c(q, qd) + g(q)`` (eq. 7);
* forward dynamics ``qdd = A(q)^-1 (tau - c - g)`` by a Cholesky factorization of A;
* one evaluation of the closed loop's right-hand side (:func:`stage`), the generic stage of
  the compiled trial (:mod:`exo_ilc.dynamics.compiled.trial`).

Models enter packed (:func:`~exo_ilc.dynamics.compiled.packing.pack_model`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from exo_ilc.dynamics.compiled.cache import STAMP
from exo_ilc.dynamics.compiled.joint_space import KA as _A
from exo_ilc.dynamics.compiled.joint_space import KAO as _AO
from exo_ilc.dynamics.compiled.joint_space import KCOL as _KCOL
from exo_ilc.dynamics.compiled.joint_space import KE as _E
from exo_ilc.dynamics.compiled.joint_space import KF as _F
from exo_ilc.dynamics.compiled.joint_space import KJ as _J
from exo_ilc.dynamics.compiled.joint_space import KN as _N
from exo_ilc.dynamics.compiled.joint_space import KO as _O
from exo_ilc.dynamics.compiled.joint_space import KR as _R
from exo_ilc.dynamics.compiled.joint_space import KS as _S
from exo_ilc.dynamics.compiled.joint_space import KW as _W
from exo_ilc.dynamics.compiled.joint_space import KWD as _WD
from exo_ilc.dynamics.compiled.joint_space import TCOL as _TCOL
from exo_ilc.dynamics.compiled.joint_space import mass as _mass
from exo_ilc.dynamics.compiled.joint_space import solve as _solve
from exo_ilc.dynamics.compiled.packing import AX as _AX
from exo_ilc.dynamics.compiled.packing import IC as _IC
from exo_ilc.dynamics.compiled.packing import LEV as _LEV
from exo_ilc.dynamics.compiled.packing import MASS as _M
from exo_ilc.dynamics.compiled.packing import PAR as _PAR
from exo_ilc.dynamics.compiled.packing import PPL as _PPL
from exo_ilc.dynamics.compiled.packing import REVOLUTE
from exo_ilc.dynamics.compiled.packing import RID as _RID
from exo_ilc.dynamics.compiled.packing import RPL as _RPL
from exo_ilc.dynamics.compiled.packing import TYPE as _TYPE
from exo_ilc.dynamics.compiled.threads import spread

__all__ = [
    "PARALLEL_MIN_STATES",
    "inverse_dynamics",
    "inverse_dynamics_batch",
    "forward_dynamics",
    "mass_matrix",
    "terms",
    "terms_batch",
    "stage",
    "rnea_kernel",
    "workspace",
]


@njit(cache=True, inline="always")
def _kinematics(F, q, K):
    """World joint frames, axes, origins, mass centres and inertias of state q into K."""
    n = F.shape[0]
    for i in range(n):
        p = int(F[i, _PAR])
        # B (scratch columns _S) = A_parent @ R_placement; O_i = O_parent + A_parent @ p_placement.
        if p < 0:
            for r in range(9):
                K[i, _S + r] = F[i, _RPL + r]
            for r in range(3):
                K[i, _O + r] = F[i, _PPL + r]
        else:
            if F[i, _RID] == 1.0:
                for r in range(9):
                    K[i, _S + r] = K[p, _A + r]
            else:
                for r in range(3):
                    for c in range(3):
                        K[i, _S + 3 * r + c] = (
                            K[p, _A + 3 * r] * F[i, _RPL + c]
                            + K[p, _A + 3 * r + 1] * F[i, _RPL + 3 + c]
                            + K[p, _A + 3 * r + 2] * F[i, _RPL + 6 + c]
                        )
            for r in range(3):
                K[i, _O + r] = (
                    K[p, _O + r]
                    + K[p, _A + 3 * r] * F[i, _PPL]
                    + K[p, _A + 3 * r + 1] * F[i, _PPL + 1]
                    + K[p, _A + 3 * r + 2] * F[i, _PPL + 2]
                )
        ax, ay, az = F[i, _AX], F[i, _AX + 1], F[i, _AX + 2]
        for r in range(3):
            K[i, _E + r] = (
                K[i, _S + 3 * r] * ax + K[i, _S + 3 * r + 1] * ay + K[i, _S + 3 * r + 2] * az
            )
        if F[i, _TYPE] == REVOLUTE:
            # Rodrigues: R_j = I + s [a]x + (1 - c) [a]x^2 (unit axis a); A_i = B @ R_j.
            s = math.sin(q[i])
            v = 1.0 - math.cos(q[i])
            r00 = 1.0 - v * (ay * ay + az * az)
            r11 = 1.0 - v * (ax * ax + az * az)
            r22 = 1.0 - v * (ax * ax + ay * ay)
            r01 = v * ax * ay - s * az
            r10 = v * ax * ay + s * az
            r02 = v * ax * az + s * ay
            r20 = v * ax * az - s * ay
            r12 = v * ay * az - s * ax
            r21 = v * ay * az + s * ax
            for r in range(3):
                b0, b1, b2 = K[i, _S + 3 * r], K[i, _S + 3 * r + 1], K[i, _S + 3 * r + 2]
                K[i, _A + 3 * r] = b0 * r00 + b1 * r10 + b2 * r20
                K[i, _A + 3 * r + 1] = b0 * r01 + b1 * r11 + b2 * r21
                K[i, _A + 3 * r + 2] = b0 * r02 + b1 * r12 + b2 * r22
        else:
            for r in range(9):
                K[i, _A + r] = K[i, _S + r]
            for r in range(3):
                K[i, _O + r] += K[i, _E + r] * q[i]
        # Mass centre r_Ci = O_i + A_i lever; J_i = A_i Ic A_i^T.
        lx, ly, lz = F[i, _LEV], F[i, _LEV + 1], F[i, _LEV + 2]
        for r in range(3):
            K[i, _R + r] = (
                K[i, _O + r]
                + K[i, _A + 3 * r] * lx
                + K[i, _A + 3 * r + 1] * ly
                + K[i, _A + 3 * r + 2] * lz
            )
        _world_inertia(F, K, K, i)


@njit(cache=True, inline="always")
def _world_inertia(F, KA, KJ, i):
    """J_i = A_i Ic_i A_i^T of body i (inertia in F, A_i in KA) into KJ (KA may be KJ)."""
    for r in range(3):  # B = A_i Ic (row r)
        for c in range(3):
            KJ[i, _S + 3 * r + c] = (
                KA[i, _A + 3 * r] * F[i, _IC + c]
                + KA[i, _A + 3 * r + 1] * F[i, _IC + 3 + c]
                + KA[i, _A + 3 * r + 2] * F[i, _IC + 6 + c]
            )
    for r in range(3):
        for c in range(r, 3):
            x = (
                KJ[i, _S + 3 * r] * KA[i, _A + 3 * c]
                + KJ[i, _S + 3 * r + 1] * KA[i, _A + 3 * c + 1]
                + KJ[i, _S + 3 * r + 2] * KA[i, _A + 3 * c + 2]
            )
            KJ[i, _J + 3 * r + c] = x
            KJ[i, _J + 3 * c + r] = x


@njit(cache=True, inline="always")
def _rnea(F, G, K, qd, qdd, gravity, tau):
    """tau = A qdd + c(q, qd) + gravity * g(q), world-frame Newton-Euler on kinematics K."""
    _motion(F, G, K, qd, qdd, gravity)
    _forces(F, K, K, tau)


@njit(cache=True, inline="always")
def _motion(F, G, K, qd, qdd, gravity):
    """Forward (motion) pass of Newton-Euler: w, wd and the origin accelerations into K."""
    n = F.shape[0]
    for i in range(n):
        p = int(F[i, _PAR])
        if p < 0:
            wx = wy = wz = 0.0
            dx = dy = dz = 0.0
            ax, ay, az = -gravity * G[0], -gravity * G[1], -gravity * G[2]
            ox, oy, oz = 0.0, 0.0, 0.0
        else:
            wx, wy, wz = K[p, _W], K[p, _W + 1], K[p, _W + 2]
            dx, dy, dz = K[p, _WD], K[p, _WD + 1], K[p, _WD + 2]
            ax, ay, az = K[p, _AO], K[p, _AO + 1], K[p, _AO + 2]
            ox, oy, oz = K[p, _O], K[p, _O + 1], K[p, _O + 2]
        # Lever from the parent's origin to this joint's origin.
        lx, ly, lz = K[i, _O] - ox, K[i, _O + 1] - oy, K[i, _O + 2] - oz
        # a_O = a_Op + wd_p x l + w_p x (w_p x l)
        cx, cy, cz = wy * lz - wz * ly, wz * lx - wx * lz, wx * ly - wy * lx
        ax += dy * lz - dz * ly + wy * cz - wz * cy
        ay += dz * lx - dx * lz + wz * cx - wx * cz
        az += dx * ly - dy * lx + wx * cy - wy * cx
        ex, ey, ez = K[i, _E], K[i, _E + 1], K[i, _E + 2]
        s, sd = qd[i], qdd[i]
        # w_p x e qd
        px, py, pz = (wy * ez - wz * ey) * s, (wz * ex - wx * ez) * s, (wx * ey - wy * ex) * s
        if F[i, _TYPE] == REVOLUTE:
            wx, wy, wz = wx + ex * s, wy + ey * s, wz + ez * s
            dx, dy, dz = dx + px + ex * sd, dy + py + ey * sd, dz + pz + ez * sd
        else:
            ax += 2.0 * px + ex * sd
            ay += 2.0 * py + ey * sd
            az += 2.0 * pz + ez * sd
        K[i, _W], K[i, _W + 1], K[i, _W + 2] = wx, wy, wz
        K[i, _WD], K[i, _WD + 1], K[i, _WD + 2] = dx, dy, dz
        K[i, _AO], K[i, _AO + 1], K[i, _AO + 2] = ax, ay, az


@njit(cache=True, inline="always")
def _forces(F, K, KJ, tau):
    """Force pass of Newton-Euler on the motion in K (from :func:`_motion`): tau.

    The world inertias are read from KJ and the joint forces written there (KJ may be K:
    a model with another's geometry reads that one's kinematics and motion).
    """
    n = F.shape[0]
    for i in range(n):
        wx, wy, wz = K[i, _W], K[i, _W + 1], K[i, _W + 2]
        dx, dy, dz = K[i, _WD], K[i, _WD + 1], K[i, _WD + 2]
        ax, ay, az = K[i, _AO], K[i, _AO + 1], K[i, _AO + 2]
        # Mass-centre acceleration a_C = a_O + wd x rc + w x (w x rc).
        rx, ry, rz = K[i, _R] - K[i, _O], K[i, _R + 1] - K[i, _O + 1], K[i, _R + 2] - K[i, _O + 2]
        cx, cy, cz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
        m = F[i, _M]
        fx = m * (ax + dy * rz - dz * ry + wy * cz - wz * cy)
        fy = m * (ay + dz * rx - dx * rz + wz * cx - wx * cz)
        fz = m * (az + dx * ry - dy * rx + wx * cy - wy * cx)
        # N = J wd + w x (J w), moment about O_i: N + rc x f.
        j = _J
        hx = KJ[i, j] * wx + KJ[i, j + 1] * wy + KJ[i, j + 2] * wz
        hy = KJ[i, j + 3] * wx + KJ[i, j + 4] * wy + KJ[i, j + 5] * wz
        hz = KJ[i, j + 6] * wx + KJ[i, j + 7] * wy + KJ[i, j + 8] * wz
        nx = KJ[i, j] * dx + KJ[i, j + 1] * dy + KJ[i, j + 2] * dz + wy * hz - wz * hy
        ny = KJ[i, j + 3] * dx + KJ[i, j + 4] * dy + KJ[i, j + 5] * dz + wz * hx - wx * hz
        nz = KJ[i, j + 6] * dx + KJ[i, j + 7] * dy + KJ[i, j + 8] * dz + wx * hy - wy * hx
        KJ[i, _F], KJ[i, _F + 1], KJ[i, _F + 2] = fx, fy, fz
        KJ[i, _N] = nx + ry * fz - rz * fy
        KJ[i, _N + 1] = ny + rz * fx - rx * fz
        KJ[i, _N + 2] = nz + rx * fy - ry * fx
    for i in range(n - 1, -1, -1):
        ex, ey, ez = K[i, _E], K[i, _E + 1], K[i, _E + 2]
        if F[i, _TYPE] == REVOLUTE:
            tau[i] = ex * KJ[i, _N] + ey * KJ[i, _N + 1] + ez * KJ[i, _N + 2]
        else:
            tau[i] = ex * KJ[i, _F] + ey * KJ[i, _F + 1] + ez * KJ[i, _F + 2]
        p = int(F[i, _PAR])
        if p >= 0:
            fx, fy, fz = KJ[i, _F], KJ[i, _F + 1], KJ[i, _F + 2]
            lx, ly, lz = (
                K[i, _O] - K[p, _O],
                K[i, _O + 1] - K[p, _O + 1],
                K[i, _O + 2] - K[p, _O + 2],
            )
            KJ[p, _F] += fx
            KJ[p, _F + 1] += fy
            KJ[p, _F + 2] += fz
            KJ[p, _N] += KJ[i, _N] + ly * fz - lz * fy
            KJ[p, _N + 1] += KJ[i, _N + 1] + lz * fx - lx * fz
            KJ[p, _N + 2] += KJ[i, _N + 2] + lx * fy - ly * fx


# --------------------------------------------------------------------- single-state API
def _cached_kernels(stamp):
    """The cached entry points of this module, closing over the package's source stamp."""

    @njit(cache=True)
    def rnea_state(F, G, q, qd, qdd, gravity, tau):
        _ = stamp  # part of numba's cache key (exo_ilc.dynamics.compiled.cache)
        n = F.shape[0]
        K = np.empty((n, _KCOL))
        _kinematics(F, q, K)
        _rnea(F, G, K, qd, qdd, gravity, tau)

    @njit(cache=True)
    def aba_state(F, G, q, qd, tau, qdd):
        _ = stamp  # part of numba's cache key (exo_ilc.dynamics.compiled.cache)
        n = F.shape[0]
        K = np.empty((n, _KCOL))
        T = np.empty((n, _TCOL))
        M = np.empty((n, n))
        b = np.empty(n)
        z = np.zeros(n)
        _kinematics(F, q, K)
        _rnea(F, G, K, qd, z, 1.0, b)
        _mass(F, K, K, T, M)
        for j in range(n):
            b[j] = tau[j] - b[j]
        _solve(M, b, qdd)

    @njit(cache=True)
    def terms_one(F, G, q, qd, M, c, g, K, T, z):
        _ = stamp  # part of numba's cache key (exo_ilc.dynamics.compiled.cache)
        _kinematics(F, q, K)
        _mass(F, K, K, T, M)
        _rnea(F, G, K, z, z, 1.0, g)
        _rnea(F, G, K, qd, z, 0.0, c)

    @njit(cache=True, nogil=True)
    def terms_range(F, G, q, qd, M, c, g, start, step):
        _ = stamp  # part of numba's cache key (exo_ilc.dynamics.compiled.cache)
        B, n = q.shape
        K = np.empty((n, _KCOL))
        T = np.empty((n, _TCOL))
        z = np.zeros(n)
        for s in range(start, B, step):
            _terms_one(F, G, q[s], qd[s], M[s], c[s], g[s], K, T, z)

    @njit(cache=True, nogil=True)
    def rnea_range(F, G, q, qd, qdd, tau, start, step):
        _ = stamp  # part of numba's cache key (exo_ilc.dynamics.compiled.cache)
        n = F.shape[0]
        K = np.empty((n, _KCOL))
        for s in range(start, q.shape[0], step):
            _kinematics(F, q[s], K)
            _rnea(F, G, K, qd[s], qdd[s], 1.0, tau[s])

    @njit(cache=True)
    def stage(Fn, Gn, Fp, Gp, shared, Kn, Kp, T, M, q, qd, u, lim, TP, ETA, k, v, b, a, sat):
        """One evaluation of the closed loop's right-hand side at (q, qd) with u held.

        v <- clip(A_nom(q) u + n_nom(q, qd)) (the robot's torque, eq. 9: one Newton-Euler pass
        with qdd = u, no inertia matrix); sat[j] <- whether joint j was clipped;
        a <- ABA_patient(q, qd, v + TP[k]) + ETA[k], computed as
        ``u + A_pat^-1 (v + TP[k] - RNEA_pat(q, qd, u)) + ETA[k]`` (the same quantity) so that
        the patient's Newton-Euler pass runs on the nominal's motion. ``lim[0] < 0`` means no
        clipping. ``shared``: both models have the same geometry and gravity (only inertias
        differ), so the patient's kinematics and motion pass are the nominal's and only its
        force pass and world inertias are computed.
        """
        _ = stamp  # part of numba's cache key (exo_ilc.dynamics.compiled.cache)
        n = Fn.shape[0]
        _kinematics(Fn, q, Kn)
        _motion(Fn, Gn, Kn, qd, u, 1.0)
        _forces(Fn, Kn, Kn, v)
        for j in range(n):
            x = v[j]
            if lim[0] >= 0.0:
                if x > lim[j]:
                    v[j] = lim[j]
                elif x < -lim[j]:
                    v[j] = -lim[j]
            sat[j] = v[j] != x
        if shared:  # the nominal's kinematics and motion, the patient's inertias
            for i in range(n):
                _world_inertia(Fp, Kn, Kp, i)
            _forces(Fp, Kn, Kp, b)
            _mass(Fp, Kn, Kp, T, M)
        else:
            _kinematics(Fp, q, Kp)
            _motion(Fp, Gp, Kp, qd, u, 1.0)
            _forces(Fp, Kp, Kp, b)
            _mass(Fp, Kp, Kp, T, M)
        for j in range(n):
            b[j] = v[j] + TP[k, j] - b[j]
        _solve(M, b, a)
        for j in range(n):
            a[j] += u[j] + ETA[k, j]

    return rnea_state, aba_state, terms_one, terms_range, rnea_range, stage


_rnea_state, _aba_state, _terms_one, _terms_range, _rnea_range, _stage = _cached_kernels(STAMP)
#: The compiled RNEA of one state, for other compiled code:
#: ``rnea_kernel(F, G, q, qd, qdd, gravity_scale, tau_out)`` on a packed model (F, G).
rnea_kernel = _rnea_state


#: Below this many states :func:`terms_batch` runs in the calling thread (starting the
#: worker threads costs more than the work).
PARALLEL_MIN_STATES = 256


def _vec(x, n):
    return np.ascontiguousarray(np.asarray(x, dtype=float).reshape(n))


def inverse_dynamics(packed, q, qd, qdd, gravity: bool = True) -> np.ndarray:
    """tau = A(q) qdd + c(q, qd) + g(q) (RNEA) of one state.

    Parameters
    ----------
    packed : (F, G)
        From :func:`pack_model`.
    q, qd, qdd : (n,) array_like
    gravity : bool
        Include g(q).

    Returns
    -------
    (n,) array
    """
    F, G = packed
    n = F.shape[0]
    tau = np.empty(n)
    _rnea_state(F, G, _vec(q, n), _vec(qd, n), _vec(qdd, n), 1.0 if gravity else 0.0, tau)
    return tau


def inverse_dynamics_batch(packed, q, qd, qdd) -> np.ndarray:
    """tau = A(q) qdd + c(q, qd) + g(q) (RNEA) of B states, in parallel from 256 states.

    Parameters
    ----------
    packed : (F, G)
        From :func:`~exo_ilc.dynamics.compiled.packing.pack_model`.
    q, qd, qdd : (B, n) array_like
        Joint positions, velocities and accelerations, one row a state.

    Returns
    -------
    (B, n) array
    """
    F, G = (np.ascontiguousarray(x, dtype=float) for x in packed)
    n = F.shape[0]
    q, qd, qdd = (
        np.ascontiguousarray(np.asarray(x, dtype=float).reshape(-1, n)) for x in (q, qd, qdd)
    )
    tau = np.empty(q.shape)
    B = q.shape[0]
    spread(_rnea_range, (F, G, q, qd, qdd, tau), B, B >= PARALLEL_MIN_STATES)
    return tau


def forward_dynamics(packed, q, qd, tau) -> np.ndarray:
    """qdd = A(q)^-1 (tau - c(q, qd) - g(q)) of one state (Pinocchio's ABA computes the same).

    Parameters
    ----------
    packed : (F, G)
        From :func:`~exo_ilc.dynamics.compiled.packing.pack_model`.
    q, qd, tau : (n,) array_like
        Joint positions, velocities and torques.

    Returns
    -------
    (n,) array
    """
    F, G = packed
    n = F.shape[0]
    qdd = np.empty(n)
    _aba_state(F, G, _vec(q, n), _vec(qd, n), _vec(tau, n), qdd)
    return qdd


def terms_batch(packed, q, qd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A(q), c(q, qd) and g(q) of B states, in parallel over the states (from 256 states).

    Parameters
    ----------
    packed : (F, G)
    q, qd : (B, n) array_like

    Returns
    -------
    A : (B, n, n) array
        Joint-space inertia matrices (eq. 2).
    c : (B, n) array
        Coriolis and centrifugal torques ``c(q, qd)``.
    g : (B, n) array
        Generalized gravity (Pinocchio's sign: ``tau = A qdd + c + g``).
    """
    F, G = packed
    n = F.shape[0]
    q = np.ascontiguousarray(np.asarray(q, dtype=float).reshape(-1, n))
    qd = np.ascontiguousarray(np.asarray(qd, dtype=float).reshape(q.shape))
    B = q.shape[0]
    M, c, g = np.empty((B, n, n)), np.empty((B, n)), np.empty((B, n))
    F = np.ascontiguousarray(F, dtype=float)
    G = np.ascontiguousarray(G, dtype=float)
    spread(_terms_range, (F, G, q, qd, M, c, g), B, B >= PARALLEL_MIN_STATES)
    return M, c, g


def terms(packed, q, qd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A(q), c(q, qd), g(q) of one state (see :func:`terms_batch`).

    Parameters
    ----------
    packed : (F, G)
        From :func:`~exo_ilc.dynamics.compiled.packing.pack_model`.
    q, qd : (n,) array_like
        Joint positions and velocities.
    """
    M, c, g = terms_batch(packed, np.atleast_2d(q), np.atleast_2d(qd))
    return M[0], c[0], g[0]


def mass_matrix(packed, q) -> np.ndarray:
    """A(q) of one state.

    Parameters
    ----------
    packed : (F, G)
        From :func:`~exo_ilc.dynamics.compiled.packing.pack_model`.
    q : (n,) array_like
        Joint positions.
    """
    return terms(packed, q, np.zeros_like(np.asarray(q, dtype=float)))[0]


@njit(cache=True, inline="always")
def stage(Fn, Gn, Fp, Gp, shared, ws, q, qd, u, lim, TP, ETA, k, v, a, sat):
    """:func:`_stage` with its workspace packed in ``ws`` (the trial driver's signature).

    Parameters
    ----------
    Fn, Gn, Fp, Gp : arrays
        Packed nominal and patient models.
    shared : bool
        Both models have the same geometry and gravity.
    ws : tuple
        From :func:`workspace`.
    q, qd, u : (n,) arrays
        Stage state and the held outer-loop input.
    lim : (n,) array
        Effort limits (``lim[0] < 0``: none).
    TP, ETA : (N, n) arrays
        Patient torque and disturbance; row k is used.
    k : int
        Sample index.
    v, a : (n,) arrays
        Out: the robot's torque and the acceleration.
    sat : (n,) bool array
        Out: where v was clipped.
    """
    Kn, Kp, T, M, b = ws
    _stage(Fn, Gn, Fp, Gp, shared, Kn, Kp, T, M, q, qd, u, lim, TP, ETA, k, v, b, a, sat)


@njit(cache=True, inline="always")
def workspace(n):
    """The work arrays of :func:`stage` for n joints.

    Parameters
    ----------
    n : int
        Number of joints.
    """
    return (np.empty((n, _KCOL)), np.empty((n, _KCOL)), np.empty((n, _TCOL)), np.empty((n, n)),
            np.empty(n))  # fmt: skip
