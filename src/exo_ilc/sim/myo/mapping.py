"""The exoskeleton's angles and the MyoArm's coordinates: positions, velocities and torques.

Frames
------
The exoskeleton's base frame (exo-ilc's URDF) has x forward, y to the left, z up; its upper
arm hangs along -z at q = 0. Its chain is abduction ``q1`` about -x, then flexion ``q2``
about the rotated -y, then the elbow ``q3`` about -y of the upper arm. A rigid cuff on the
upper arm adds a third angle, the humerus' residual axial rotation ``psi`` about the upper
arm's long axis z (the cuff holds it at its value; the exoskeleton has no joint for it):

    R_exo(q1, q2, psi) = Rx(-q1) Ry(-q2) Rz(psi)          (exoskeleton base coordinates)

The MyoArm (MoBL-ARMS) thorax frame has x anterior, y up, z lateral (to the right), so the
thorax frame sees the exoskeleton's rotation as ``R = P R_exo P^T`` with
``P = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]`` (exoskeleton x, y, z are thorax x, -z, y). MoBL
orients the humerus relative to the thorax by a Y-X-Y sequence on the hinges
``elv_angle`` (e, plane of elevation), ``shoulder_elv`` (s), ``shoulder1_r2`` (c, held at
-e by an equality constraint) and ``shoulder_rot`` (r, axial rotation):

    R = R_A(e) R_B(s) R_A(c + r)

with A the model's elevation-plane axis (about 2.4 degrees from the thorax y axis) and B its
elevation axis (about 3.4 degrees from -x; A and B are orthogonal to 3e-6, not exactly).
The clavicle and scapula hinges follow ``shoulder_elv`` through the model's equality
constraints and are undone by their "unrot" partners, so R is the humerus' orientation
relative to the thorax whenever those constraints hold (MuJoCo holds them softly: measured
within 1e-4 rad over a passive fall). The elbow is one coordinate, ``q3 = elbow_flexion``
(the model's axis lies within 3 degrees of the exoskeleton's).

Plane 0 is abduction (e = 0: s = q1) and plane 90 degrees is flexion (e = pi/2: s = q2).
Model to exoskeleton, :meth:`ShoulderMapping.to_exo`, is smooth wherever the exoskeleton's
own chart is (cos q2 != 0: at q2 = 90 degrees the abduction axis is the humerus' long axis).
Exoskeleton to model, :meth:`ShoulderMapping.to_model`, is a Davenport (A, B, A)
decomposition, singular at s = 0 (arm hanging), where only the sum of the plane and the
axial rotation is defined: there the plane is taken from a hint.

Torques
-------
With ``x = (q1, q2, psi, q3)`` and the model's ``m = (e, s, c, r, elbow)``, the chart gives
``xd = J(m) md`` (:meth:`ShoulderMapping.jacobian`, analytic: ``J = [E^-1 P^T W; elbow]``
with W the model's joint axes in thorax coordinates and E the exoskeleton's). Generalized
forces tau_x on x do the same work on the model as ``tau_m = J^T tau_x`` (virtual work:
``tau_m . md = tau_x . J md = tau_x . xd`` exactly), i.e. a pure torque
``P E^-T (tau1, tau2, tau_psi)`` on the humerus relative to the thorax plus tau3 on the
elbow. Where the Davenport chart is invertible this is ``J^-T`` of the forward map; J^T
itself is defined everywhere the exoskeleton's chart is, including at s = 0.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["ShoulderMapping", "MOBL_PLANE_AXIS", "MOBL_ELEVATION_AXIS", "EXO_TO_THORAX"]

#: ``elv_angle_r`` (and ``shoulder1_r2_r``, ``shoulder_rot_r``) axis of the shipped myoarm_r.
MOBL_PLANE_AXIS = np.array([0.0048, 0.999089, 0.0424])
#: ``shoulder_elv_r`` axis of the shipped myoarm_r.
MOBL_ELEVATION_AXIS = np.array([-0.998261, 0.0023, 0.058898])
#: Exoskeleton base coordinates to MoBL thorax coordinates (columns: exo x, y, z).
EXO_TO_THORAX = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@njit(cache=True, inline="always")
def _rot(axis, angle):
    """Rodrigues: the rotation by ``angle`` about the unit ``axis``."""
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = axis[0], axis[1], axis[2]
    t = 1.0 - c
    R = np.empty((3, 3))
    R[0, 0] = c + t * x * x
    R[0, 1] = t * x * y - s * z
    R[0, 2] = t * x * z + s * y
    R[1, 0] = t * x * y + s * z
    R[1, 1] = c + t * y * y
    R[1, 2] = t * y * z - s * x
    R[2, 0] = t * x * z - s * y
    R[2, 1] = t * y * z + s * x
    R[2, 2] = c + t * z * z
    return R


@njit(cache=True)
def _model_rotation(A, B, e, s, t):
    """R_A(e) R_B(s) R_A(t), the humerus relative to the thorax."""
    return _rot(A, e) @ _rot(B, s) @ _rot(A, t)


@njit(cache=True)
def _exo_angles(Rx):
    """(q1, q2, psi) of ``Rx = Rx(-q1) Ry(-q2) Rz(psi)`` (exoskeleton coordinates)."""
    b = np.arctan2(Rx[0, 2], np.hypot(Rx[0, 0], Rx[0, 1]))
    a = np.arctan2(-Rx[1, 2], Rx[2, 2])
    psi = np.arctan2(-Rx[0, 1], Rx[0, 0])
    return -a, -b, psi


@njit(cache=True)
def _exo_rotation(q1, q2, psi):
    """Rx(-q1) Ry(-q2) Rz(psi)."""
    ex = np.array([1.0, 0.0, 0.0])
    ey = np.array([0.0, 1.0, 0.0])
    ez = np.array([0.0, 0.0, 1.0])
    return _rot(ex, -q1) @ _rot(ey, -q2) @ _rot(ez, psi)


@njit(cache=True)
def to_exo_kernel(A, B, P, m, x, J):  # pragma: no cover - compiled
    """x = (q1, q2, psi, q3) of m = (e, s, c, r, elbow); J (4, 5) = dx/dm, in place.

    Parameters
    ----------
    A, B : (3,) arrays
        The model's shoulder rotation axes (plane of elevation, elevation).
    P : (3, 3) array
        The thorax-to-exoskeleton frame change.
    m : (5,) array
        The model's coordinates.
    x : (4,) array
        Out: the exoskeleton's angles and the axial rotation.
    J : (4, 5) array
        Out: the Jacobian dx/dm.
    """
    e, s = m[0], m[1]
    RAe = _rot(A, e)
    RAeB = RAe @ _rot(B, s)
    R = RAeB @ _rot(A, m[2] + m[3])
    Rx = P.T @ R @ P
    q1, q2, psi = _exo_angles(Rx)
    x[0], x[1], x[2], x[3] = q1, q2, psi, m[4]
    # Angular velocity of the humerus in thorax coordinates: W md (columns e, s, c, r).
    W = np.empty((3, 4))
    W[:, 0] = A
    W[:, 1] = RAe @ B
    W[:, 2] = RAeB @ A
    W[:, 3] = W[:, 2]
    # ... and in exoskeleton coordinates: E (q1d, q2d, psid), E = [-x, -Rx(a) y, Rx(a)Ry(b) z].
    a, b = -q1, -q2
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    E = np.empty((3, 3))
    E[0, 0], E[1, 0], E[2, 0] = -1.0, 0.0, 0.0
    E[0, 1], E[1, 1], E[2, 1] = 0.0, -ca, -sa
    E[0, 2], E[1, 2], E[2, 2] = sb, -sa * cb, ca * cb
    Js = np.linalg.solve(E, P.T @ W)
    J[:, :] = 0.0
    J[:3, :4] = Js
    J[3, 4] = 1.0


@njit(cache=True)
def _davenport(A, B, R, e_hint, tiny):
    """(e, s, t) with ``R = R_A(e) R_B(s) R_A(t)``, s in [0, pi]; e = e_hint where s ~ 0."""
    k = A @ B
    n2 = 1.0 - k * k
    n = np.sqrt(n2)
    e1 = (B - k * A) / n
    e2 = np.cross(A, B) / n
    w = R @ A
    cs = (w @ A - k * k) / n2
    wp1, wp2 = w @ e1, w @ e2
    sn2 = (wp1 * wp1 + wp2 * wp2) / n2 - (1.0 - cs) ** 2 * k * k
    sn = np.sqrt(max(sn2, 0.0))
    s = np.arctan2(sn, cs)
    if sn < tiny:  # arm hanging: R = R_A(e + t), the split is the hint's
        e = e_hint
        Rt = _rot(A, -e) @ R @ _rot(B, -s)
        v = Rt @ e1
        return e, s, np.arctan2(v @ e2, v @ e1)
    e = np.arctan2(wp2, wp1) - np.arctan2(-sn, (1.0 - cs) * k)
    v = R.T @ A
    t = np.arctan2(sn, (1.0 - cs) * k) - np.arctan2(v @ e2, v @ e1)
    return e, s, t


def _wrap(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return float(-((np.pi - angle) % (2.0 * np.pi)) + np.pi)


class ShoulderMapping:
    """The exoskeleton's (q1, q2, psi, q3) and the MyoArm's (e, s, c, r, elbow), both ways.

    Parameters
    ----------
    plane_axis : (3,) array_like
        A, the axis of ``elv_angle``, ``shoulder1_r2`` and ``shoulder_rot`` (thorax
        coordinates); default the shipped model's.
    elevation_axis : (3,) array_like
        B, the axis of ``shoulder_elv``; default the shipped model's.

    Notes
    -----
    See the module's text for the frames, the sequences and the torque mapping. Angles in
    rad; ``m = (e, s, c, r, elbow)`` with ``c = shoulder1_r2`` (the model holds ``c = -e``).

    Examples
    --------
    >>> mp = ShoulderMapping()
    >>> m = mp.to_model([0.4, 0.3, 0.0, 0.5])
    >>> np.allclose(mp.to_exo(m), [0.4, 0.3, 0.0, 0.5], atol=1e-12, rtol=0)
    True
    """

    def __init__(self, plane_axis=MOBL_PLANE_AXIS, elevation_axis=MOBL_ELEVATION_AXIS):
        A = np.asarray(plane_axis, dtype=float)
        B = np.asarray(elevation_axis, dtype=float)
        self.A = A / np.linalg.norm(A)
        self.B = B / np.linalg.norm(B)
        self.P = EXO_TO_THORAX.copy()

    def to_exo(self, m) -> np.ndarray:
        """The exoskeleton's ``(q1, q2, psi, q3)`` of the model's coordinates.

        Parameters
        ----------
        m : (5,) array_like
            ``(elv_angle, shoulder_elv, shoulder1_r2, shoulder_rot, elbow_flexion)``.

        Returns
        -------
        (4,) array
        """
        return self.to_exo_jacobian(m)[0]

    def jacobian(self, m) -> np.ndarray:
        """``J = d(q1, q2, psi, q3) / d(e, s, c, r, elbow)``, shape (4, 5).

        Parameters
        ----------
        m : (5,) array_like
            The model's coordinates, as in :meth:`to_exo`.

        Returns
        -------
        (4, 5) array
            ``xd = J md``; the model's generalized forces of exoskeleton torques tau_x
            (doing the same work) are ``J.T @ tau_x``.
        """
        return self.to_exo_jacobian(m)[1]

    def to_exo_jacobian(self, m) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`to_exo` and :meth:`jacobian` in one evaluation.

        Parameters
        ----------
        m : (5,) array_like
            The model's coordinates.

        Returns
        -------
        x : (4,) array
        J : (4, 5) array
        """
        m = np.asarray(m, dtype=float).reshape(5)
        x, J = np.empty(4), np.empty((4, 5))
        to_exo_kernel(self.A, self.B, self.P, m, x, J)
        return x, J

    def to_model(self, x, plane_hint: float = 0.0, tiny: float = 1e-12) -> np.ndarray:
        """The model's ``(e, s, c, r, elbow)`` of the exoskeleton's ``(q1, q2, psi, q3)``.

        Parameters
        ----------
        x : (4,) array_like
            ``(q1, q2, psi, q3)`` (rad).
        plane_hint : float
            The plane of elevation used where it is undefined (sin s below ``tiny``: the arm
            hanging).
        tiny : float
            The threshold on sin s.

        Returns
        -------
        (5,) array
            With ``c = -e`` (the model's constraint) and ``r = t + e``, angles wrapped to
            (-pi, pi].
        """
        x = np.asarray(x, dtype=float).reshape(4)
        R = self.P @ _exo_rotation(x[0], x[1], x[2]) @ self.P.T
        e, s, t = _davenport(self.A, self.B, R, float(plane_hint), float(tiny))
        e = _wrap(e)
        return np.array([e, s, -e, _wrap(t + e), x[3]])

    def model_velocity(self, m, xd) -> np.ndarray:
        """Model velocities ``md`` (with ``cd = -ed``) that give exoskeleton velocities xd.

        Parameters
        ----------
        m : (5,) array_like
            The model's coordinates.
        xd : (4,) array_like
            ``(q1d, q2d, psid, q3d)``.

        Returns
        -------
        (5,) array
            The least-squares solution (exact where the chart is invertible; at s = 0 the
            plane's rate is the smallest that does it).
        """
        J = self.jacobian(m)
        Jr = np.column_stack([J[:, 0] - J[:, 2], J[:, 1], J[:, 3], J[:, 4]])
        v = np.linalg.lstsq(Jr, np.asarray(xd, dtype=float).reshape(4), rcond=1e-12)[0]
        return np.array([v[0], v[1], -v[0], v[2], v[3]])
