"""The compiled fast path for serial chains of three revolute joints.

The same quantities as the generic kernels (:mod:`exo_ilc.dynamics.compiled.generic`:
kinematics, Newton-Euler, A(q), its solve), written on tuples of scalars (numba keeps them in
registers, every loop unrolled) and in *canonical joint frames*: each joint frame is turned
(once, when the model is packed, :func:`pack3`) so that its axis is z. Then a joint rotation
is ``Rz(q)`` (12 multiplications to apply instead of 27 plus the Rodrigues matrix), the world
joint axis is a column of the parent's rotation, and the bodies' inertias act in their own
frames (``A Ic A^T`` is never formed). The generic kernels stay the reference
(tests/test_engines.py checks one against the other on general 3-R geometries).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from exo_ilc.dynamics.compiled.packing import AX as _AX
from exo_ilc.dynamics.compiled.packing import IC as _IC
from exo_ilc.dynamics.compiled.packing import LEV as _LEV
from exo_ilc.dynamics.compiled.packing import MASS as _M
from exo_ilc.dynamics.compiled.packing import PPL as _PPL
from exo_ilc.dynamics.compiled.packing import RPL as _RPL

__all__ = ["P3COL", "pack3", "stage"]

#: Columns of a canonical 3-R row (:func:`pack3`).
_P_RPL, _P_PPL, _P_M, _P_LEV, _P_IC, _P_RID = 0, 9, 12, 13, 16, 22
P3COL = 23


def _canonical_frame(axis: np.ndarray) -> np.ndarray:
    """A rotation C (columns x', y', axis) with C @ z = axis; exact for coordinate axes."""
    a = np.asarray(axis, dtype=float)
    k = int(np.argmin(np.abs(a)))
    x = np.zeros(3)
    x[k] = 1.0
    x = x - a[k] * a
    x = x / np.linalg.norm(x)
    return np.column_stack([x, np.cross(a, x), a])


def pack3(F: np.ndarray) -> np.ndarray:
    """The fast path's form of a packed serial 3-revolute model: canonical joint frames.

    Joint frame i is replaced by frame i' = i @ C_i with z along the joint axis
    (:func:`_canonical_frame`), so the joint's rotation is ``Rz(q_i)``. Per joint: the
    placement rotation ``C_p^T R_pl C_i`` (9, row-major; C of the base is I) and translation
    ``C_p^T p_pl`` (3) in the parent's canonical frame, the mass, the lever ``C_i^T l`` (3),
    the rotational inertia about the mass centre ``C_i^T Ic C_i`` as (xx, xy, xz, yy, yz, zz)
    and 1 where the placement rotation is exactly the identity.

    Parameters
    ----------
    F : (..., 3, NCOL) array
        From :func:`pack_model` (or a stack of them), serial chains of three revolutes.

    Returns
    -------
    (..., 3, P3COL) array
    """
    F = np.asarray(F, dtype=float)
    out = np.zeros((*F.shape[:-1], P3COL))
    for idx in np.ndindex(*F.shape[:-2]):
        Cp = np.eye(3)
        for i in range(3):
            row = F[idx + (i,)]
            C = _canonical_frame(row[_AX : _AX + 3])
            R = Cp.T @ row[_RPL : _RPL + 9].reshape(3, 3) @ C
            Ic = C.T @ row[_IC : _IC + 9].reshape(3, 3) @ C
            o = out[idx + (i,)]
            o[_P_RPL : _P_RPL + 9] = R.reshape(9)
            o[_P_PPL : _P_PPL + 3] = Cp.T @ row[_PPL : _PPL + 3]
            o[_P_M] = row[_M]
            o[_P_LEV : _P_LEV + 3] = C.T @ row[_LEV : _LEV + 3]
            o[_P_IC : _P_IC + 6] = Ic[0, 0], Ic[0, 1], Ic[0, 2], Ic[1, 1], Ic[1, 2], Ic[2, 2]
            o[_P_RID] = float(np.array_equal(R, np.eye(3)))
            Cp = C
    return out


@njit(cache=True, inline="always")
def _mm(a, b):
    return (
        a[0] * b[0] + a[1] * b[3] + a[2] * b[6],
        a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
        a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
        a[3] * b[0] + a[4] * b[3] + a[5] * b[6],
        a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
        a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
        a[6] * b[0] + a[7] * b[3] + a[8] * b[6],
        a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
        a[6] * b[2] + a[7] * b[5] + a[8] * b[8],
    )


@njit(cache=True, inline="always")
def _mv(a, x, y, z):
    return (
        a[0] * x + a[1] * y + a[2] * z,
        a[3] * x + a[4] * y + a[5] * z,
        a[6] * x + a[7] * y + a[8] * z,
    )


@njit(cache=True, inline="always")
def _mtv(a, v):
    """a^T v."""
    return (
        a[0] * v[0] + a[3] * v[1] + a[6] * v[2],
        a[1] * v[0] + a[4] * v[1] + a[7] * v[2],
        a[2] * v[0] + a[5] * v[1] + a[8] * v[2],
    )


@njit(cache=True, inline="always")
def _rz(B, c, s):
    """B @ Rz(q) with c = cos q, s = sin q (B row-major)."""
    return (
        c * B[0] + s * B[1], c * B[1] - s * B[0], B[2],
        c * B[3] + s * B[4], c * B[4] - s * B[3], B[5],
        c * B[6] + s * B[7], c * B[7] - s * B[6], B[8],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _cr(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def _jv(J, x):
    """J x for the symmetric J = (xx, xy, xz, yy, yz, zz)."""
    return (
        J[0] * x[0] + J[1] * x[1] + J[2] * x[2],
        J[1] * x[0] + J[3] * x[1] + J[4] * x[2],
        J[2] * x[0] + J[4] * x[1] + J[5] * x[2],
    )


@njit(cache=True, inline="always")
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(cache=True, inline="always")
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True, inline="always")
def _sc(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


@njit(cache=True, inline="always")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def _row9(P, i):
    return (
        P[i, 0], P[i, 1], P[i, 2], P[i, 3], P[i, 4], P[i, 5], P[i, 6], P[i, 7], P[i, 8],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _child3(P, i, Ap, Op, c, s):
    """World rotation, origin, axis and mass-centre lever of body i (parent Ap, Op)."""
    B = Ap if P[i, _P_RID] == 1.0 else _mm(Ap, _row9(P, i))
    O = _add(Op, _mv(Ap, P[i, _P_PPL], P[i, _P_PPL + 1], P[i, _P_PPL + 2]))
    A = _rz(B, c, s)
    r = _mv(A, P[i, _P_LEV], P[i, _P_LEV + 1], P[i, _P_LEV + 2])
    return A, O, (B[2], B[5], B[8]), r


@njit(cache=True, inline="always")
def _kin3(P, cs):
    """Kinematics of the chain: ((A1, A2, A3), (O1, O2, O3), (e1, e2, e3), (r1, r2, r3))."""
    c0, s0, c1, s1, c2, s2 = cs
    B1 = _row9(P, 0)
    A1 = _rz(B1, c0, s0)
    O1 = (P[0, _P_PPL], P[0, _P_PPL + 1], P[0, _P_PPL + 2])
    e1 = (B1[2], B1[5], B1[8])
    r1 = _mv(A1, P[0, _P_LEV], P[0, _P_LEV + 1], P[0, _P_LEV + 2])
    A2, O2, e2, r2 = _child3(P, 1, A1, O1, c1, s1)
    A3, O3, e3, r3 = _child3(P, 2, A2, O2, c2, s2)
    return (A1, A2, A3), (O1, O2, O3), (e1, e2, e3), (r1, r2, r3)


@njit(cache=True, inline="always")
def _step3(w, wd, a, l, e, s, sd):
    """Origin acceleration, angular velocity and acceleration of a revolute child."""
    a = _add(_add(a, _cr(wd, l)), _cr(w, _cr(w, l)))
    wd = _add(_add(wd, _sc(_cr(w, e), s)), _sc(e, sd))
    w = _add(w, _sc(e, s))
    return w, wd, a


@njit(cache=True, inline="always")
def _centre3(w, wd, a, r, A):
    """Mass-centre acceleration (world) and w, wd in the body's frame."""
    ac = _add(_add(a, _cr(wd, r)), _cr(w, _cr(w, r)))
    return ac, _mtv(A, w), _mtv(A, wd)


@njit(cache=True, inline="always")
def _motion3(G, kin, qd, qdd):
    """Newton-Euler motion pass; per body (mass-centre acceleration, w and wd in body frame)."""
    As, Os, es, rs = kin
    e1, e2, e3 = es
    w1 = _sc(e1, qd[0])
    d1 = _sc(e1, qdd[0])
    a1 = (-G[0], -G[1], -G[2])
    w2, d2, a2 = _step3(w1, d1, a1, _sub(Os[1], Os[0]), e2, qd[1], qdd[1])
    w3, d3, a3 = _step3(w2, d2, a2, _sub(Os[2], Os[1]), e3, qd[2], qdd[2])
    return (
        _centre3(w1, d1, a1, rs[0], As[0]),
        _centre3(w2, d2, a2, rs[1], As[1]),
        _centre3(w3, d3, a3, rs[2], As[2]),
    )


@njit(cache=True, inline="always")
def _ic(P, i):
    return (
        P[i, _P_IC], P[i, _P_IC + 1], P[i, _P_IC + 2], P[i, _P_IC + 3], P[i, _P_IC + 4],
        P[i, _P_IC + 5],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _wrench3(P, i, A, r, mo):
    """Force and moment about the body's origin (world) of body i in motion mo."""
    ac, wb, db = mo
    f = _sc(ac, P[i, _P_M])
    Ic = _ic(P, i)
    nb = _add(_jv(Ic, db), _cr(wb, _jv(Ic, wb)))
    return f, _add(_mv(A, nb[0], nb[1], nb[2]), _cr(r, f))


@njit(cache=True, inline="always")
def _tau3(P, kin, mo):
    """Joint torques of the chain (force pass), as (tau_1, tau_2, tau_3)."""
    As, Os, es, rs = kin
    f3, n3 = _wrench3(P, 2, As[2], rs[2], mo[2])
    f2, n2 = _wrench3(P, 1, As[1], rs[1], mo[1])
    f1, n1 = _wrench3(P, 0, As[0], rs[0], mo[0])
    t3 = _dot(es[2], n3)
    n2 = _add(_add(n2, n3), _cr(_sub(Os[2], Os[1]), f3))
    f2 = _add(f2, f3)
    t2 = _dot(es[1], n2)
    n1 = _add(_add(n1, n2), _cr(_sub(Os[1], Os[0]), f2))
    return _dot(es[0], n1), t2, t3


@njit(cache=True, inline="always")
def _mass3(P, kin):
    """The six entries of A(q) (eq. 2): A00, A01, A02, A11, A12, A22."""
    As, Os, es, rs = kin
    A1, A2, A3 = As
    O1, O2, O3 = Os
    e1, e2, e3 = es
    r1, r2, r3 = rs
    m0, m1, m2 = P[0, _P_M], P[1, _P_M], P[2, _P_M]
    c2, c3 = _add(O2, r2), _add(O3, r3)  # mass centres of bodies 2 and 3
    # T_a(i) = e_a x (c_i - O_a).
    t11 = _cr(e1, r1)
    t12, t22 = _cr(e1, _sub(c2, O1)), _cr(e2, r2)
    t13, t23, t33 = _cr(e1, _sub(c3, O1)), _cr(e2, _sub(c3, O2)), _cr(e3, r3)
    # e_a . J_i e_b = (A_i^T e_a) . Ic_i (A_i^T e_b); A_i^T e_i = z.
    I1, I2, I3 = _ic(P, 0), _ic(P, 1), _ic(P, 2)
    u21 = _mtv(A2, e1)
    u31, u32 = _mtv(A3, e1), _mtv(A3, e2)
    g21 = _jv(I2, u21)
    g31, g32 = _jv(I3, u31), _jv(I3, u32)
    a00 = m0 * _dot(t11, t11) + I1[5] + m1 * _dot(t12, t12) + _dot(u21, g21)
    a00 += m2 * _dot(t13, t13) + _dot(u31, g31)
    a01 = m1 * _dot(t12, t22) + g21[2] + m2 * _dot(t13, t23) + _dot(u32, g31)
    a02 = m2 * _dot(t13, t33) + g31[2]
    a11 = m1 * _dot(t22, t22) + I2[5] + m2 * _dot(t23, t23) + _dot(u32, g32)
    a12 = m2 * _dot(t23, t33) + g32[2]
    a22 = m2 * _dot(t33, t33) + I3[5]
    return a00, a01, a02, a11, a12, a22


@njit(cache=True, inline="always")
def _solve3(A, b0, b1, b2):
    """A^-1 b for the SPD 3x3 (A00, A01, A02, A11, A12, A22): unrolled LDL^T, 3 divisions."""
    a00, a01, a02, a11, a12, a22 = A
    i0 = 1.0 / a00
    l10 = a01 * i0
    l20 = a02 * i0
    d1 = a11 - l10 * a01
    i1 = 1.0 / d1
    l21 = (a12 - l20 * a01) * i1
    i2 = 1.0 / (a22 - l20 * a02 - l21 * l21 * d1)
    y1 = b1 - l10 * b0
    y2 = b2 - l20 * b0 - l21 * y1
    x2 = y2 * i2
    x1 = y1 * i1 - l21 * x2
    x0 = b0 * i0 - l10 * x1 - l20 * x2
    return x0, x1, x2


@njit(cache=True, inline="always")
def _stage3(Pn, Gn, Pp, Gp, shared, q, qd, u, lim, TP, ETA, k, v, a, sat):
    """:func:`_stage` for a serial chain of three revolute joints (same quantities)."""
    cs = (
        math.cos(q[0]), math.sin(q[0]), math.cos(q[1]), math.sin(q[1]), math.cos(q[2]),
        math.sin(q[2]),
    )  # fmt: skip
    kn = _kin3(Pn, cs)
    mo = _motion3(Gn, kn, qd, u)
    v[0], v[1], v[2] = _tau3(Pn, kn, mo)
    for j in range(3):
        x = v[j]
        if lim[0] >= 0.0:
            if x > lim[j]:
                v[j] = lim[j]
            elif x < -lim[j]:
                v[j] = -lim[j]
        sat[j] = v[j] != x
    if shared:
        kp = kn
    else:
        kp = _kin3(Pp, cs)
        mo = _motion3(Gp, kp, qd, u)
    p0, p1, p2 = _tau3(Pp, kp, mo)
    x0, x1, x2 = _solve3(
        _mass3(Pp, kp), v[0] + TP[k, 0] - p0, v[1] + TP[k, 1] - p1, v[2] + TP[k, 2] - p2
    )
    a[0] = x0 + u[0] + ETA[k, 0]
    a[1] = x1 + u[1] + ETA[k, 1]
    a[2] = x2 + u[2] + ETA[k, 2]


@njit(cache=True, inline="always")
def stage(Fn, Gn, Fp, Gp, shared, ws, q, qd, u, lim, TP, ETA, k, v, a, sat):
    """:func:`_stage3` in the trial driver's signature (Fn, Fp: canonical, :func:`pack3`).

    Parameters
    ----------
    Fn, Gn, Fp, Gp : arrays
        Canonical nominal and patient models (:func:`pack3`), gravities.
    shared : bool
        Both models have the same geometry and gravity.
    ws : tuple
        Unused (the fast path keeps its state in registers).
    q, qd, u : (3,) arrays
        Stage state and the held outer-loop input.
    lim : (3,) array
        Effort limits (``lim[0] < 0``: none).
    TP, ETA : (N, 3) arrays
        Patient torque and disturbance; row k is used.
    k : int
        Sample index.
    v, a : (3,) arrays
        Out: the robot's torque and the acceleration.
    sat : (3,) bool array
        Out: where v was clipped.
    """
    _stage3(Fn, Gn, Fp, Gp, shared, q, qd, u, lim, TP, ETA, k, v, a, sat)
