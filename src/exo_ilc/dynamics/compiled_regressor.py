"""Compiled (numba) forward dynamics and joint-torque regressor at many samples.

The identification's residuals (:mod:`exo_ilc.dynamics.fit_residuals`) need, at every sample
of every trial it holds and at every step of its solver, ``a = FD(q, qd, tau)``, ``A(q)^-1``
and the regressor ``Y(q, qd, a)`` -- what Pinocchio's ``aba``, ``computeMinverse`` and
``computeJointTorqueRegressor`` compute one sample per call. :meth:`CompiledChain.dynamics`
computes them for a batch of samples in one compiled loop (scalar code, no temporaries per
sample), by Featherstone's recursions in the joint frames (motion vectors ``[linear,
angular]``, as Pinocchio's):

* velocities ``v_i`` and accelerations at zero joint acceleration ``a0_i`` (gravity as the
  base's acceleration, the velocity products), and ``J_ik``, body i's acceleration per unit
  ``qdd_k``;
* ``A = sum_i J_i^T I_i J_i`` (Cholesky-factored) and ``h = RNEA(q, qd, 0)``, so
  ``a = A^-1 (tau - h)``;
* every body's spatial force ``I_i acc_i + v_i x* (I_i v_i)`` as a linear map of its ten
  parameters (Pinocchio's order ``m, m c, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz``, the inertia
  about the joint frame's origin), carried to every joint on its way to the base: ``Y``.

Compiled at its first call (about 10 s), cached on disk like the package's other kernels
(:mod:`exo_ilc.dynamics.compiled`). Agreement with Pinocchio and the identification's
per-sample loop: ``tests/test_identification_compiled.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from exo_ilc.dynamics.compiled.packing import AX, PAR, PRISMATIC, TYPE, pack_model

__all__ = ["CompiledChain"]


@njit(cache=True, inline="always", error_model="numpy")
def _act_inv(R, p, m, out):
    """out = motion m (6) of the parent, in the child's frame (R, p: child in parent)."""
    x = m[0] - (p[1] * m[5] - p[2] * m[4])
    y = m[1] - (p[2] * m[3] - p[0] * m[5])
    z = m[2] - (p[0] * m[4] - p[1] * m[3])
    for r in range(3):
        out[r] = R[0, r] * x + R[1, r] * y + R[2, r] * z
        out[3 + r] = R[0, r] * m[3] + R[1, r] * m[4] + R[2, r] * m[5]


@njit(cache=True, inline="always", error_model="numpy")
def _act_force(R, p, f, out):
    """out += force f (6) of the child, in the parent's frame."""
    lx = R[0, 0] * f[0] + R[0, 1] * f[1] + R[0, 2] * f[2]
    ly = R[1, 0] * f[0] + R[1, 1] * f[1] + R[1, 2] * f[2]
    lz = R[2, 0] * f[0] + R[2, 1] * f[1] + R[2, 2] * f[2]
    out[0] += lx
    out[1] += ly
    out[2] += lz
    for r in range(3):
        out[3 + r] += R[r, 0] * f[3] + R[r, 1] * f[4] + R[r, 2] * f[5]
    out[3] += p[1] * lz - p[2] * ly
    out[4] += p[2] * lx - p[0] * lz
    out[5] += p[0] * ly - p[1] * lx


@njit(cache=True, inline="always", error_model="numpy")
def _body_map(v, a, out):
    """out (6, 10): a body's spatial force ``I a + v x* (I v)`` as a map of its parameters."""
    vx, vy, vz, wx, wy, wz = v[0], v[1], v[2], v[3], v[4], v[5]
    cx = a[0] + (wy * vz - wz * vy)
    cy = a[1] + (wz * vx - wx * vz)
    cz = a[2] + (wx * vy - wy * vx)
    dx, dy, dz = a[3], a[4], a[5]
    out[:, :] = 0.0
    out[0, 0], out[1, 0], out[2, 0] = cx, cy, cz
    # linear part of the m c columns: ([dw]x + [w]x [w]x) e_k
    out[0, 1] = -(wy * wy + wz * wz)
    out[1, 1] = dz + wx * wy
    out[2, 1] = -dy + wx * wz
    out[0, 2] = -dz + wx * wy
    out[1, 2] = -(wx * wx + wz * wz)
    out[2, 2] = dx + wy * wz
    out[0, 3] = dy + wx * wz
    out[1, 3] = -dx + wy * wz
    out[2, 3] = -(wx * wx + wy * wy)
    # angular part of the m c columns: e_k x c
    out[4, 1], out[5, 1] = -cz, cy
    out[3, 2], out[5, 2] = cz, -cx
    out[3, 3], out[4, 3] = -cy, cx
    # I columns (xx, xy, yy, xz, yz, zz): E dw + w x (E w), E the unit symmetric matrix
    _inertia_column(out, 4, dx, 0.0, 0.0, wx, 0.0, 0.0, wx, wy, wz)
    _inertia_column(out, 5, dy, dx, 0.0, wy, wx, 0.0, wx, wy, wz)
    _inertia_column(out, 6, 0.0, dy, 0.0, 0.0, wy, 0.0, wx, wy, wz)
    _inertia_column(out, 7, dz, 0.0, dx, wz, 0.0, wx, wx, wy, wz)
    _inertia_column(out, 8, 0.0, dz, dy, 0.0, wz, wy, wx, wy, wz)
    _inertia_column(out, 9, 0.0, 0.0, dz, 0.0, 0.0, wz, wx, wy, wz)


@njit(cache=True, inline="always", error_model="numpy")
def _inertia_column(out, k, e0, e1, e2, g0, g1, g2, wx, wy, wz):
    out[3, k] = e0 + (wy * g2 - wz * g1)
    out[4, k] = e1 + (wz * g0 - wx * g2)
    out[5, k] = e2 + (wx * g1 - wy * g0)


@njit(cache=True, inline="always", error_model="numpy")
def _kinematics(b, Rpl, ppl, axis, prismatic, parent, base, S, q, qd, R, p, v, a0, J):
    """Joint placements, body velocities, zero-qdd accelerations and ``J`` at sample b."""
    n = S.shape[0]
    for i in range(n):
        x, y, z = axis[i, 0], axis[i, 1], axis[i, 2]
        if prismatic[i]:
            for r in range(3):
                for c in range(3):
                    R[i, r, c] = Rpl[i, r, c]
                p[i, r] = ppl[i, r] + q[b, i] * (
                    Rpl[i, r, 0] * x + Rpl[i, r, 1] * y + Rpl[i, r, 2] * z
                )
        else:
            s_, c_ = np.sin(q[b, i]), np.cos(q[b, i])
            t = 1.0 - c_
            rj = (
                (c_ + t * x * x, t * x * y - s_ * z, t * x * z + s_ * y),
                (t * x * y + s_ * z, c_ + t * y * y, t * y * z - s_ * x),
                (t * x * z - s_ * y, t * y * z + s_ * x, c_ + t * z * z),
            )
            for r in range(3):
                for c in range(3):
                    R[i, r, c] = (
                        Rpl[i, r, 0] * rj[0][c] + Rpl[i, r, 1] * rj[1][c] + Rpl[i, r, 2] * rj[2][c]
                    )
                p[i, r] = ppl[i, r]
        par = parent[i]
        qv = qd[b, i]
        if par >= 0:
            _act_inv(R[i], p[i], v[par], v[i])
            _act_inv(R[i], p[i], a0[par], a0[i])
            for k in range(n):
                _act_inv(R[i], p[i], J[par, k], J[i, k])
        else:
            for c in range(6):
                v[i, c] = 0.0
            _act_inv(R[i], p[i], base, a0[i])
            for k in range(n):
                for c in range(6):
                    J[i, k, c] = 0.0
        for c in range(6):
            v[i, c] += qv * S[i, c]
        # a0 += v x (S qd)
        ml0, ml1, ml2 = qv * S[i, 0], qv * S[i, 1], qv * S[i, 2]
        ma0, ma1, ma2 = qv * S[i, 3], qv * S[i, 4], qv * S[i, 5]
        vl0, vl1, vl2, w0, w1, w2 = v[i, 0], v[i, 1], v[i, 2], v[i, 3], v[i, 4], v[i, 5]
        a0[i, 0] += w1 * ml2 - w2 * ml1 + vl1 * ma2 - vl2 * ma1
        a0[i, 1] += w2 * ml0 - w0 * ml2 + vl2 * ma0 - vl0 * ma2
        a0[i, 2] += w0 * ml1 - w1 * ml0 + vl0 * ma1 - vl1 * ma0
        a0[i, 3] += w1 * ma2 - w2 * ma1
        a0[i, 4] += w2 * ma0 - w0 * ma2
        a0[i, 5] += w0 * ma1 - w1 * ma0
        for c in range(6):
            J[i, i, c] = S[i, c]


@njit(cache=True, inline="always", error_model="numpy")
def _mass_and_bias(b, inertia, S, parent, R, p, v, a0, J, tau, A, f, rhs, w6, Iw):
    """``A = sum J^T I J`` (lower triangle) and ``rhs = tau - h`` at sample b."""
    n = S.shape[0]
    # A = sum_i J_i^T I_i J_i ; f_i = I_i a0_i + v_i x* (I_i v_i)
    for k in range(n):
        for m in range(n):
            A[k, m] = 0.0
    for i in range(n):
        I6 = inertia[i]
        for m in range(n):
            for r in range(6):
                acc = 0.0
                for c in range(6):
                    acc += I6[r, c] * J[i, m, c]
                w6[r] = acc
            for k in range(m, n):
                acc = 0.0
                for r in range(6):
                    acc += J[i, k, r] * w6[r]
                A[k, m] += acc
        for r in range(6):
            acc = 0.0
            acc2 = 0.0
            for c in range(6):
                acc += I6[r, c] * a0[i, c]
                acc2 += I6[r, c] * v[i, c]
            f[i, r] = acc
            Iw[r] = acc2
        vl0, vl1, vl2, w0, w1, w2 = v[i, 0], v[i, 1], v[i, 2], v[i, 3], v[i, 4], v[i, 5]
        f[i, 0] += w1 * Iw[2] - w2 * Iw[1]
        f[i, 1] += w2 * Iw[0] - w0 * Iw[2]
        f[i, 2] += w0 * Iw[1] - w1 * Iw[0]
        f[i, 3] += w1 * Iw[5] - w2 * Iw[4] + vl1 * Iw[2] - vl2 * Iw[1]
        f[i, 4] += w2 * Iw[3] - w0 * Iw[5] + vl2 * Iw[0] - vl0 * Iw[2]
        f[i, 5] += w0 * Iw[4] - w1 * Iw[3] + vl0 * Iw[1] - vl1 * Iw[0]
    for i in range(n - 1, -1, -1):
        acc = 0.0
        for c in range(6):
            acc += S[i, c] * f[i, c]
        rhs[i] = tau[b, i] - acc
        if parent[i] >= 0:
            _act_force(R[i], p[i], f[i], f[parent[i]])


@njit(cache=True, inline="always", error_model="numpy")
def _cholesky(A, L):
    """``A = L L^T`` from A's lower triangle."""
    n = A.shape[0]
    # Cholesky A = L L^T (lower triangle of A filled), then a = A^-1 rhs
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        d = np.sqrt(d)
        L[j, j] = d
        for r in range(j + 1, n):
            e = A[r, j]
            for k in range(j):
                e -= L[r, k] * L[j, k]
            L[r, j] = e / d


@njit(cache=True, inline="always", error_model="numpy")
def _regressor(b, S, parent, R, p, v, a0, J, a, Y, w6, Phi, Fm, Fp, col):
    """``Y(q, qd, a)`` at sample b: every body's force map carried to each joint below it."""
    n = S.shape[0]
    for r in range(n):
        for c in range(10 * n):
            Y[b, r, c] = 0.0
    for i in range(n):
        for c in range(6):
            acc = a0[i, c]
            for k in range(n):
                acc += J[i, k, c] * a[b, k]
            w6[c] = acc
        _body_map(v[i], w6, Phi)
        for r in range(6):
            for c in range(10):
                Fm[r, c] = Phi[r, c]
        j = i
        while True:
            for c in range(10):
                acc = 0.0
                for r in range(6):
                    acc += S[j, r] * Fm[r, c]
                Y[b, j, 10 * i + c] = acc
            par = parent[j]
            if par < 0:
                break
            for c in range(10):
                for r in range(6):
                    col[r] = Fm[r, c]
                    Fp[r, c] = 0.0
                for r in range(6):
                    w6[r] = 0.0
                _act_force(R[j], p[j], col, w6)
                for r in range(6):
                    Fp[r, c] = w6[r]
            for r in range(6):
                for c in range(10):
                    Fm[r, c] = Fp[r, c]
            j = par


@njit(cache=True, error_model="numpy")
def _kernel(Rpl, ppl, axis, prismatic, parent, gravity, inertia, q, qd, tau, want, a, Ainv, Y):
    B, n = q.shape
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    v = np.empty((n, 6))
    a0 = np.empty((n, 6))
    J = np.zeros((n, n, 6))
    f = np.empty((n, 6))
    S = np.zeros((n, 6))
    A = np.empty((n, n))
    L = np.empty((n, n))
    rhs = np.empty(n)
    w6 = np.empty(6)
    Iw = np.empty(6)
    base = np.zeros(6)
    Phi = np.empty((6, 10))
    Fm = np.empty((6, 10))
    Fp = np.empty((6, 10))
    col = np.empty(6)
    for i in range(n):
        for c in range(3):
            S[i, (0 if prismatic[i] else 3) + c] = axis[i, c]
    for c in range(3):
        base[c] = -gravity[c]
    for b in range(B):
        _kinematics(b, Rpl, ppl, axis, prismatic, parent, base, S, q, qd, R, p, v, a0, J)
        _mass_and_bias(b, inertia, S, parent, R, p, v, a0, J, tau, A, f, rhs, w6, Iw)
        _cholesky(A, L)
        _chol_solve(L, rhs, a[b])
        if not want:
            continue
        for j in range(n):  # A^-1, column by column
            for r in range(n):
                rhs[r] = 1.0 if r == j else 0.0
            _chol_solve(L, rhs, Ainv[b, :, j])
        _regressor(b, S, parent, R, p, v, a0, J, a, Y, w6, Phi, Fm, Fp, col)


@njit(cache=True, inline="always", error_model="numpy")
def _chol_solve(L, rhs, out):
    n = rhs.size
    y = np.empty(n)
    for r in range(n):
        e = rhs[r]
        for k in range(r):
            e -= L[r, k] * y[k]
        y[r] = e / L[r, r]
    for r in range(n - 1, -1, -1):
        e = y[r]
        for k in range(r + 1, n):
            e -= L[k, r] * out[k]
        out[r] = e / L[r, r]


def _spatial_inertia(pi):
    """The 6x6 spatial inertia (``[linear, angular]``) of ten dynamic parameters."""
    m, h = pi[0], pi[1:4]
    xx, xy, yy, xz, yz, zz = pi[4:]
    skew = np.array([[0.0, -h[2], h[1]], [h[2], 0.0, -h[0]], [-h[1], h[0], 0.0]])
    out = np.zeros((6, 6))
    out[:3, :3] = m * np.eye(3)
    out[:3, 3:] = -skew
    out[3:, :3] = skew
    out[3:, 3:] = [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]
    return out


class CompiledChain:
    """A Pinocchio model's kinematic tree for :meth:`dynamics` (axes, kinds, parents, gravity).

    Parameters
    ----------
    model : pinocchio.Model
        Revolute and prismatic joints of one coordinate each (any axis, chain or tree). Its
        joint placements and inertias are read at every call (an identification changes
        them), the rest once.

    Raises
    ------
    UnsupportedChainError
        Another joint kind.
    """

    def __init__(self, model):
        F, G = pack_model(model)
        self.n = F.shape[0]
        self.axis = np.ascontiguousarray(F[:, AX : AX + 3])
        self.prismatic = np.ascontiguousarray(F[:, TYPE] == PRISMATIC)
        self.parent = np.ascontiguousarray(F[:, PAR].astype(np.int64))
        self.gravity = np.ascontiguousarray(G, dtype=float)

    def dynamics(self, model, q, qd, tau, regressor: bool = True):
        """``FD``, ``A^-1`` and (``regressor``) ``Y(q, qd, a)`` at every sample.

        Parameters
        ----------
        model : pinocchio.Model
            The model now (its joint placements and body inertias).
        q, qd, tau : (B, n) arrays
        regressor : bool
            Also ``A^-1`` and ``Y``.

        Returns
        -------
        a : (B, n) array
            ``FD(q, qd, tau)`` (Pinocchio's ``aba``).
        Ainv : (B, n, n) array or None
            ``A(q)^-1`` (``computeMinverse``).
        Y : (B, n, 10 n) array or None
            ``Y(q, qd, a)`` (``computeJointTorqueRegressor``), Pinocchio's parameter order.
        """
        B, n = q.shape
        joints = range(1, n + 1)
        Rpl = np.stack([np.asarray(model.jointPlacements[j].rotation) for j in joints])
        ppl = np.stack([np.asarray(model.jointPlacements[j].translation) for j in joints])
        inertia = np.stack(
            [_spatial_inertia(model.inertias[j].toDynamicParameters()) for j in joints]
        )
        a = np.empty((B, n))
        Ainv = np.empty((B if regressor else 1, n, n))
        Y = np.empty((B if regressor else 1, n, 10 * n))
        q, qd, tau = (np.ascontiguousarray(x, dtype=float) for x in (q, qd, tau))
        _kernel(
            np.ascontiguousarray(Rpl), np.ascontiguousarray(ppl), self.axis, self.prismatic,
            self.parent, self.gravity, inertia, q, qd, tau, regressor, a, Ainv, Y,
        )  # fmt: skip
        return a, (Ainv if regressor else None), (Y if regressor else None)
