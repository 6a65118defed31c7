"""Baseline ILC laws beside the paper's, on the same :class:`~exo_ilc.control.base.LearningLaw`.

They are the classical neighbours of the paper's sgnPDD^2 law (Arimoto's PD-type law, its
P-type and linear PDD^2 relatives, and Q-filtered variants; see Bristow, Tharayil and
Alleyne, "A survey of iterative learning control", IEEE Control Systems 26(3), 2006).

All update the *feedforward* u_ff; the current-trial PD feedback stays in the plant (open-closed
ILC). Sampled data are strictly causal -- u[k] first shows in q[k+1] -- so the laws that use
the error sample by sample read it one sample ahead (``e[k+1]`` updates ``u[k]``), the usual
discrete-time choice for relative degree one in the lifted sense.

* :class:`NoLearning` -- closed loop only: u_ff = 0 on every trial.
* :class:`PType` -- ``u+ = u + Gp e``.
* :class:`PDType` -- Arimoto: ``u+ = u + Gp e + Gd ed``.
* :class:`PDD2` -- the paper's law without sgn: ``u+ = u + Gp e + Gd ed + Gdd edd``.
* :class:`QFiltered` -- any law followed by a zero-phase low-pass Q (scipy ``filtfilt``).

The model-based laws (norm-optimal, gradient, inverse model) are in
:mod:`exo_ilc.control.model_based`.
"""

from __future__ import annotations

import numpy as np

from exo_ilc.control.base import (
    LawWrapper,
    LearningLaw,
    LearningUpdate,
    TrialData,
    as_gain,
    as_number,
)
from exo_ilc.control.lifted import JointAnalysis, LiftedJoint
from exo_ilc.errors import ExoIlcInputError

__all__ = [
    "LinearLaw",
    "NoLearning",
    "PType",
    "PDType",
    "PDD2",
    "QFiltered",
    "lead",
]


def lead(x: np.ndarray) -> np.ndarray:
    """x shifted one sample ahead (x[k+1] at k), the last sample held at zero.

    Parameters
    ----------
    x : (N, ...) array
        Samples along the first axis.

    Returns
    -------
    (N, ...) array
    """
    out = np.zeros_like(x)
    out[:-1] = x[1:]
    return out


class LinearLaw(LearningLaw):
    """A law whose update is linear in the trial's errors (lifted analysis applies).

    The base of the linear laws here and in :mod:`exo_ilc.control.model_based`; it does not
    implement :meth:`~exo_ilc.control.base.LearningLaw.update` itself.

    Each such law carries its own lifted operator (:meth:`shifted_step`), its symbol
    (:meth:`symbol`) and what is known of its spectrum on a finite trial (:meth:`spectrum`),
    so that :func:`exo_ilc.control.analysis.analyze` needs to know no law by name.
    """

    n: int

    def shifted_step(self, j: int, model: LiftedJoint, dt: float = 1e-3):
        """(M, N - 1) of ``x+ = M x + c`` on the shifted input x = u[:-1] of joint j.

        The error that matters is e[1:], which depends on u[:-1] only (strict causality).
        ``M`` is a callable on (N-1,) arrays with ``M.T`` its transpose.

        Parameters
        ----------
        j : int
            Joint index (0-based).
        model : LiftedJoint
            Joint j's lifted closed-loop model.
        dt : float
            Sample period (s).
        """
        raise NotImplementedError

    def symbol(self, j: int, model: LiftedJoint, dt: float = 1e-3):
        """Frequency response m(e^jw) of M on w in [0, pi]: the N -> infinity picture.

        Parameters
        ----------
        j : int
            Joint index (0-based).
        model : LiftedJoint
            Joint j's lifted closed-loop model.
        dt : float
            Sample period (s).

        Returns
        -------
        w : (K,) array
        m : (K,) array (complex or real)
        """
        raise NotImplementedError

    def spectrum(self, j: int, model: LiftedJoint, dt: float = 1e-3) -> JointAnalysis:
        """rho(M) and ||M||_2 of joint j (default: both from the symbol, N -> infinity).

        Parameters
        ----------
        j : int
            Joint index (0-based).
        model : LiftedJoint
            Joint j's lifted closed-loop model.
        dt : float
            Sample period (s).

        Returns
        -------
        JointAnalysis
        """
        limit = float(np.abs(self.symbol(j, model, dt)[1]).max())
        return JointAnalysis(
            limit, 1.0 - limit, limit, 1.0 - limit, limit, "symbol (N -> inf approximation)"
        )


class NoLearning(LearningLaw):
    """Closed loop only (PD feedback, no feedforward): the baseline a law must beat."""

    name = "pd_feedback_only"

    def update(self, trial: TrialData) -> LearningUpdate:
        """Zero feedforward for every trial: only the PD feedback acts.

        Overrides :meth:`LearningLaw.update`.
        """
        return LearningUpdate(np.zeros_like(trial.u_ff))


class PDD2(LinearLaw):
    """Linear PDD^2-type law: ``u+[k] = u[k] + Gp e[k+1] + Gd ed[k+1] + Gdd edd[k+1]``.

    Parameters
    ----------
    gp, gd, gdd : float or (n,) array_like
        Learning gains per joint (Gdd multiplies the acceleration error, which responds to
        u_ff[k] in the same sample: it is read without the lead).
    n : int
    name : str
    """

    name = "pdd2_linear"

    def __init__(self, gp, gd, gdd, n: int = 3, name: str | None = None, feedback=None):
        self.n = n
        law = name or self.name
        self.gp, self.gd, self.gdd = (
            as_gain(f"{law} {k}", g, n) for g, k in ((gp, "gp"), (gd, "gd"), (gdd, "gdd"))
        )
        self.feedback = feedback  # needed for the lifted analysis of the edd term
        if name:
            self.name = name

    def update(self, trial: TrialData) -> LearningUpdate:
        """Next trial's feedforward ``u + Gp e[k+1] + Gd ed[k+1] + Gdd edd[k]``.

        Overrides :meth:`LearningLaw.update`.
        """
        step = self.gp * lead(trial.e) + self.gd * lead(trial.ed) + self.gdd * trial.edd
        return LearningUpdate(trial.u_ff + step)

    def symbol(self, j, model, dt=1e-3):
        """``m = 1 - Gp z Hq - Gd z Hv`` (minus the Gdd term through the PD loop) of joint j.

        Overrides :meth:`LinearLaw.symbol`.
        """
        w, z, Hq, Hv = model.frequency_response()
        m = 1 - self.gp[j] * z * Hq - self.gd[j] * z * Hv
        if self.gdd[j]:
            kp, kv = self._feedback(j)
            m = m - self.gdd[j] * (1 - kp * Hq - kv * Hv)
        return w, m

    def spectrum(self, j, model, dt=1e-3):
        """rho(M) and ||M||_2 of joint j from M's diagonal.

        Overrides :meth:`LinearLaw.spectrum`.

        M is lower-triangular Toeplitz: every eigenvalue is its diagonal, exactly, and
        ||M_N||_2 <= sup |m| for every N.
        """
        step = self.gp[j] * model.h_q[1] + self.gd[j] * model.h_v[1] + self.gdd[j]
        diag = 1.0 - step
        rho = abs(float(diag))
        gap = float(step) if diag >= 0 else 1.0 - rho
        limit = float(np.abs(self.symbol(j, model, dt)[1]).max())
        return JointAnalysis(
            rho, gap, limit, 1.0 - limit, limit, "diagonal (exact); norm: symbol, bound for all N"
        )

    def _feedback(self, j):
        if self.feedback is None:
            raise ExoIlcInputError("the lifted analysis of Gdd needs the feedback gains")
        return self.feedback.kp[j], self.feedback.kv[j]

    def shifted_step(self, j, model, dt=1e-3):
        """The lower-triangular Toeplitz M of this law on joint j's lifted model.

        Overrides :meth:`LinearLaw.shifted_step`.
        """
        gp, gd, gdd = self.gp[j], self.gd[j], self.gdd[j]
        if gdd != 0:
            kp, kv = self._feedback(j)
        n1 = model.N - 1

        def pad(x):
            return np.concatenate([x, [0.0]])

        def M(x):
            u = pad(x)
            yq, yv = model.P(u), model.Pv(u)
            out = x - gp * yq[1:] - gd * yv[1:]
            if gdd:
                # qdd = u_ff + kp e + kv ed + ... -> d qdd / d u = I - kp P_q - kv P_v
                acc = u - kp * yq - kv * yv
                out = out - gdd * acc[:-1]
            return out

        def MT(y):
            w = pad(y)
            out = y.copy()
            shifted = np.concatenate([[0.0], y])  # (S^T y) with the first row dropped
            out = out - gp * model.PT(shifted)[:-1] - gd * model.PvT(shifted)[:-1]
            if gdd:
                out = out - gdd * (w - kp * model.PT(w) - kv * model.PvT(w))[:-1]
            return out

        M.T = MT
        return M, n1


class PType(PDD2):
    """P-type ILC: ``u+[k] = u[k] + Gp e[k+1]``.

    Parameters
    ----------
    gp : float or (n,) array_like
        Learning gain per joint.
    n : int
        Number of joints.
    name : str, optional
        Name in tables and file names (default ``p_type``).
    """

    name = "p_type"

    def __init__(self, gp, n: int = 3, name: str | None = None):
        super().__init__(gp, 0.0, 0.0, n, name)


class PDType(PDD2):
    """PD-type (Arimoto) ILC: ``u+[k] = u[k] + Gp e[k+1] + Gd ed[k+1]``.

    Parameters
    ----------
    gp, gd : float or (n,) array_like
        Learning gains per joint (position and velocity error).
    n : int
        Number of joints.
    name : str, optional
        Name in tables and file names (default ``pd_type``).
    """

    name = "pd_type"

    def __init__(self, gp, gd, n: int = 3, name: str | None = None):
        super().__init__(gp, gd, 0.0, n, name)


class QFiltered(LinearLaw, LawWrapper):
    """``u+ = Q(inner update)`` with Q a zero-phase Butterworth low-pass (``filtfilt``).

    Parameters
    ----------
    inner : LearningLaw
    cutoff_hz : float
        Cut-off frequency (Hz).
    order : int
        Butterworth order (the forward-backward pass doubles it).
    """

    def __init__(self, inner: LearningLaw, cutoff_hz: float = 5.0, order: int = 2):
        LawWrapper.__init__(self, inner)
        self.cutoff_hz = as_number("Q-filter cutoff_hz", cutoff_hz, 0.0, open_lo=True)
        self.order = int(as_number("Q-filter order", order, 1, 20))
        self.n = getattr(inner, "n", 3)
        self.name = f"q_filtered_{inner.name}"
        self._ba: dict[float, tuple] = {}

    def _filter(self, x: np.ndarray, dt: float) -> np.ndarray:
        nyquist = 0.5 / dt
        if self.cutoff_hz >= nyquist:
            raise ExoIlcInputError(f"Q cut-off {self.cutoff_hz} Hz is above Nyquist {nyquist} Hz")
        from scipy.signal import butter, filtfilt  # slow to import: on first use

        if dt not in self._ba:
            self._ba[dt] = butter(self.order, self.cutoff_hz / nyquist)
        b, a = self._ba[dt]
        # Gustafsson initial conditions: no padding transients at the trial ends.
        return filtfilt(b, a, x, axis=0, method="gust")

    def update(self, trial: TrialData) -> LearningUpdate:
        """The inner law's next feedforward through the zero-phase Q filter.

        Overrides :meth:`LearningLaw.update`.
        """
        up = self.inner.update(trial)
        return LearningUpdate(self._filter(up.u_ff, trial.dt), up.info)

    def symbol(self, j, model, dt=1e-3):
        """|Q|^2 times the inner law's symbol (filtfilt applies Q forwards and backwards).

        Overrides :meth:`LinearLaw.symbol`.
        """
        from scipy.signal import butter, freqz

        w, inner = self.inner.symbol(j, model, dt)
        b, a = butter(self.order, self.cutoff_hz / (0.5 / dt))
        _, Hf = freqz(b, a, worN=w)
        return w, np.abs(Hf) ** 2 * inner

    def shifted_step(self, j, model, dt: float = 1e-3):
        """``Q M_inner`` on joint j: the inner law's step followed by the zero-phase filter.

        Overrides :meth:`LinearLaw.shifted_step`.
        """
        inner, n1 = self.inner.shifted_step(j, model, dt=dt)

        def Q(x):
            return self._filter(x, dt)

        def M(x):
            return Q(inner(x))

        # filtfilt is (nearly) symmetric: Q^T ~ Q (exact away from the ends).
        M.T = lambda y: inner.T(Q(y))
        return M, n1
