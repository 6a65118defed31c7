"""The joint-space inertia matrix A(q) of the generic kernels, and solves with it.

:func:`mass` builds A(q) from world-frame kinematics (the workspace rows of
:mod:`exo_ilc.dynamics.compiled.generic`) by composite bodies, quadratic in the number of
joints; :func:`solve` is an in-place Cholesky solve. Both are inlined into the generic
kernels.
"""

from __future__ import annotations

import math

from numba import njit

from exo_ilc.dynamics.compiled.packing import MASS as _M
from exo_ilc.dynamics.compiled.packing import PAR as _PAR
from exo_ilc.dynamics.compiled.packing import REVOLUTE
from exo_ilc.dynamics.compiled.packing import TYPE as _TYPE

__all__ = [
    "TCOL",
    "KCOL",
    "KA",
    "KO",
    "KE",
    "KR",
    "KJ",
    "KW",
    "KWD",
    "KAO",
    "KF",
    "KN",
    "KS",
    "mass",
    "solve",
]

#: Columns of the composite-body scratch buffer of :func:`mass`.
TCOL = 10
#: Column layout of a kinematics workspace row (body j) of the generic kernels: world
#: rotation A (9), joint origin O, world axis e, mass centre r_C, world inertia J (9), angular
#: velocity w and acceleration wd, origin acceleration a_O, joint force f and moment n,
#: scratch (9); KCOL columns in all.
KA, KO, KE, KR, KJ, KW, KWD, KAO, KF, KN, KS = 0, 9, 12, 15, 18, 27, 30, 33, 36, 39, 42
KCOL = 51
_O, _E, _R, _J = KO, KE, KR, KJ


@njit(cache=True, inline="always")
def mass(F, K, KJ, T, M):
    """A(q) into M from kinematics K by composite bodies in the world frame (eq. 2).

    Geometry from K, world inertias from KJ (may be K); T is an (n, :data:`TCOL`) scratch buffer.
    With every quantity about the world origin no frame transformation is needed: the
    composite body of joint i (its subtree) is a sum of mass ``m``, first moment ``h = sum m
    r_C`` and rotational inertia ``I_O = sum J + m (|r_C|^2 1 - r_C r_C^T)``; its momentum
    when joint i alone moves at unit rate is ``p = m v_O + w x h``, ``L = h x v_O + I_O w``
    (``w = e_i``, ``v_O = O_i x e_i`` for a revolute joint; ``w = 0``, ``v_O = e_i`` for a
    prismatic one), and ``A_ji = e_j . (L + p x O_j)`` (revolute j) or ``e_j . p``
    (prismatic j) for j = i and its ancestors. Quadratic in n, where the quasi-base vectors
    of eq. 2 summed body by body are cubic.
    """
    n = F.shape[0]
    for a in range(n):
        for b in range(n):
            M[a, b] = 0.0  # joints on different branches of a tree stay uncoupled
    for i in range(n):  # bodies about the world origin: m, h (1:4), I_O (4:10: xx yy zz xy xz yz)
        m = F[i, _M]
        cx, cy, cz = K[i, _R], K[i, _R + 1], K[i, _R + 2]
        T[i, 0] = m
        T[i, 1], T[i, 2], T[i, 3] = m * cx, m * cy, m * cz
        T[i, 4] = KJ[i, _J] + m * (cy * cy + cz * cz)
        T[i, 5] = KJ[i, _J + 4] + m * (cx * cx + cz * cz)
        T[i, 6] = KJ[i, _J + 8] + m * (cx * cx + cy * cy)
        T[i, 7] = KJ[i, _J + 1] - m * cx * cy
        T[i, 8] = KJ[i, _J + 2] - m * cx * cz
        T[i, 9] = KJ[i, _J + 5] - m * cy * cz
    for i in range(n - 1, 0, -1):  # composite bodies: children have larger indices
        p = int(F[i, _PAR])
        if p >= 0:
            for c in range(TCOL):
                T[p, c] += T[i, c]
    for i in range(n):
        ex, ey, ez = K[i, _E], K[i, _E + 1], K[i, _E + 2]
        m, hx, hy, hz = T[i, 0], T[i, 1], T[i, 2], T[i, 3]
        if F[i, _TYPE] == REVOLUTE:
            ox, oy, oz = K[i, _O], K[i, _O + 1], K[i, _O + 2]
            vx, vy, vz = oy * ez - oz * ey, oz * ex - ox * ez, ox * ey - oy * ex
            px = m * vx + ey * hz - ez * hy
            py = m * vy + ez * hx - ex * hz
            pz = m * vz + ex * hy - ey * hx
            lx = hy * vz - hz * vy + T[i, 4] * ex + T[i, 7] * ey + T[i, 8] * ez
            ly = hz * vx - hx * vz + T[i, 7] * ex + T[i, 5] * ey + T[i, 9] * ez
            lz = hx * vy - hy * vx + T[i, 8] * ex + T[i, 9] * ey + T[i, 6] * ez
        else:
            px, py, pz = m * ex, m * ey, m * ez
            lx, ly, lz = hy * ez - hz * ey, hz * ex - hx * ez, hx * ey - hy * ex
        j = i
        while j >= 0:
            fx, fy, fz = K[j, _E], K[j, _E + 1], K[j, _E + 2]
            if F[j, _TYPE] == REVOLUTE:
                ox, oy, oz = K[j, _O], K[j, _O + 1], K[j, _O + 2]
                x = (
                    fx * (lx + py * oz - pz * oy)
                    + fy * (ly + pz * ox - px * oz)
                    + fz * (lz + px * oy - py * ox)
                )
            else:
                x = fx * px + fy * py + fz * pz
            M[i, j] = x
            M[j, i] = x
            j = int(F[j, _PAR])


@njit(cache=True, inline="always")
def solve(M, rhs, out):
    """out = M^-1 rhs by an in-place Cholesky factorization of the SPD matrix M.

    The factor's diagonal is stored inverted (one division per row, not per entry).
    """
    n = M.shape[0]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= M[j, k] * M[j, k]
        r = 1.0 / math.sqrt(s)
        M[j, j] = r
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= M[i, k] * M[j, k]
            M[i, j] = s * r
    for i in range(n):
        s = rhs[i]
        for k in range(i):
            s -= M[i, k] * out[k]
        out[i] = s * M[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= M[k, i] * out[k]
        out[i] = s * M[i, i]
