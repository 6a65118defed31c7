"""One trial's constrained update as a sparse convex QP (OSQP), checked after the solver.

* :class:`LiftedQP` -- the lifted closed loop of eq. (18) enters through its state equations
  (equality constraints, O(N) non-zeros, no dense N x N matrix), the torque limits as
  ``l <= A x <= u`` rows; with ``coupled=True`` the state equations are a coupled LTV
  model's, set every trial (the limit-aware step of
  :class:`~exo_ilc.control.newton.NewtonILC`).

Every step :meth:`LiftedQP.solve` returns is checked against the torque limits after the
solver, on the model itself (the step simulated through the state equations, not the
solver's own state variables): OSQP's answer is feasible only to its tolerances, and when
its polishing fails the unpolished iterate can leave the limits (measured: the first
constrained update at N = 5001 on ``weak_actuators`` exceeded joint 1's 4 N m limit by up
to 0.066 N m on 564 samples). A step over a limit is solved again at a 100 x tighter
tolerance with polishing, warm-started where the solver stopped; what is then still over is
made feasible sample by sample (:meth:`LiftedQP.enforce_limits`). Measured on that case
(``weak_actuators``, 5 s at 1 kHz, trial 1's update): the unpolished step after 100
iterations was 0.046 N m over joint 1's limit on 538 samples; solved again (375 more
iterations, 3 s) it is within the limits with nothing left to correct, and trial 2's RMS
error is 0.0233 / 0.0608 / 0.0194 rad against 0.0201 / 0.0615 / 0.0208 rad with the step that
was over (correcting the unpolished step sample by sample alone: 0.0311 rad on joint 1).

Why OSQP and not scipy: ``scipy.optimize`` has no sparse QP solver (``lsq_linear`` takes
box bounds on the variables only; the torque limits are a banded polytope), and
``minimize(method="trust-constr")`` on this problem is orders of magnitude slower
(measured in ``benchmarks/constraints.py``); OSQP solves the sparse QP with N = 5001 in well
under a second per trial and warm-starts from the last trial's solution.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from exo_ilc.control.base import PDFeedback, as_number
from exo_ilc.control.lifted import closed_loop_filters
from exo_ilc.control.torque_limits import LIMIT_RTOL, TorqueMap, torque_excess
from exo_ilc.errors import ExoIlcInputError

__all__ = ["LiftedQP", "feasible_scale", "MAX_STEP_DQ"]


def _solved(res) -> bool:
    """Whether an OSQP result holds a usable (solved, finite) primal solution."""
    return res.x is not None and "solved" in res.info.status and bool(np.all(np.isfinite(res.x)))


#: The largest position change (rad) a corrected step may predict before the correction is
#: taken as run away: far outside the re-linearization's validity.
MAX_STEP_DQ = 1.0


def feasible_scale(base: np.ndarray, tau: np.ndarray, bound: np.ndarray) -> float:
    """The largest ``alpha`` in [0, 1] with ``|base + alpha (tau - base)| <= bound``.

    The predicted torque is affine in the step, so scaling the step scales its change of
    torque. Samples where ``base`` itself is over the bound (the limits fell below the last
    trial's torque) cannot be helped by scaling and are left out.

    Parameters
    ----------
    base : (N, n) array
        The torque with no step (N m).
    tau : (N, n) array
        The torque with the whole step (N m).
    bound : (N, n) or (n,) array
        The limits (N m).

    Returns
    -------
    float

    Examples
    --------
    >>> feasible_scale(np.zeros((1, 1)), np.full((1, 1), 4.0), np.ones(1))
    0.25
    """
    bound = np.broadcast_to(bound, base.shape)
    d = np.where(np.isfinite(tau), tau - base, np.inf)
    ok = np.abs(base) <= bound
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(d > 0, (bound - base) / d, np.where(d < 0, (-bound - base) / d, np.inf))
    room = np.where(ok, room, np.inf)
    return float(np.clip(np.min(room, initial=1.0), 0.0, 1.0))


class LiftedQP:
    """One trial's constrained norm-optimal update as a sparse QP (OSQP), O(N) memory.

    Variables, per joint j: the feedforward change du_j (N) and the predicted changes of
    position and velocity dq_j, dv_j (N each). The lifted closed loop of eq. (18) under PD
    feedback and ZOH (the plant's own discretization, :func:`closed_loop_filters`) enters as
    state equations ``(dq, dv)[k+1] = F (dq, dv)[k] + G du[k]``, ``(dq, dv)[0] = 0``. The
    problem::

        min  q ||e - dq||^2 + r ||du||^2
        s.t. lo_k <= A_k (du_k - Kp dq_k - Kv dv_k) + Jq_k dq_k + Jv_k dv_k <= hi_k

    with ``lo, hi = -+margin limit - tau_k`` and ``tau_k`` the torque of the last trial's
    command at its state (``Jq = Jv = 0`` unless the torque map carries derivatives). The
    constraint matrix has 2 n N rows of <= 4 non-zeros and n N rows of 3 n non-zeros.

    Parameters
    ----------
    feedback : PDFeedback
    dt : float
    N : int
        Samples per trial.
    q, r : float
        Weights of the tracking error and of the input change.
    eps_abs, eps_rel : float
        OSQP's absolute and relative tolerances (solution polished on the active set).
    max_iter : int
        OSQP's iteration limit.
    coupled : bool
        False (default): the decoupled per-joint LTI loop above, fixed for every trial.
        True: the state equations are those of a coupled linear time-varying model,
        ``x[k+1] = A_k x[k] + B_k du[k]`` with ``x = (dq_1..dq_n, dv_1..dv_n)`` (the state
        order of :class:`~exo_ilc.control.ltv.LTVLifted` built by the patient model, output
        ``C = [I 0]``), whose matrices are handed to :meth:`solve` every trial (``state=``);
        the rows then hold ``1 + 2 n + n`` non-zeros each (2 n N rows), still O(N).
    polishing : bool
        Whether OSQP polishes its solution on the active set (default True; False, with a
        small ``max_iter`` or loose tolerances, is a solver stopped early).

    Notes
    -----
    Newton-type ILC with torque limits (:class:`~exo_ilc.control.newton.NewtonILC`,
    ``constrained=True``) uses ``coupled=True``: the step is the norm-optimal one on the
    re-identified, re-linearized closed loop, within the same torque rows.
    """

    def __init__(
        self,
        feedback: PDFeedback,
        dt: float,
        N: int,
        q=1.0,
        r=1e-5,
        eps_abs=1e-4,
        eps_rel=1e-3,
        max_iter=20000,
        coupled: bool = False,
        polishing: bool = True,
    ):
        import osqp

        self.coupled = bool(coupled)

        self.kp, self.kv = feedback.kp, feedback.kv
        self.n, self.N = feedback.kp.size, int(N)
        self.dt = as_number("constrained QP dt", dt, 0.0, open_lo=True)
        if self.N < 2:
            raise ExoIlcInputError(f"constrained QP needs at least 2 samples, got {N!r}")
        self.q = as_number("constrained norm-optimal q", q, 0.0, open_lo=True)
        self.r = as_number("constrained norm-optimal r", r, 0.0, open_lo=True)
        n, N = self.n, self.N
        nv = 3 * n * N
        self.nv = nv
        # --- objective (diagonal) ---
        diag = np.zeros(nv)
        for j in range(n):
            diag[self._iu(j)] = self.r
            diag[self._iq(j)] = self.q
        # The solver's unknowns are y = x / s; s = 1: du, dq and dv enter unscaled.
        self._s = np.ones(nv)
        self._P = sp.diags(2.0 * diag * self._s * self._s, format="csc")
        # --- equality rows: state equations ---
        self._G = np.array([self.dt * self.dt / 2, self.dt])
        rows, cols, vals = self._coupled_rows() if self.coupled else self._decoupled_rows()
        self.n_eq = 2 * n * N
        # --- torque rows: sample k, joint i; pattern fixed, values set per trial ---
        k = np.arange(N)
        self._trow, self._tcol, self._tkind = [], [], []
        for i in range(n):
            for j in range(n):
                for kind, ix in ((0, self._iu(j)), (1, self._iq(j)), (2, self._iv(j))):
                    self._trow.append(self.n_eq + i * N + k)
                    self._tcol.append(ix)
                    self._tkind.append((i, j, kind))
        self.m = self.n_eq + n * N
        self._n_eq_nnz = sum(v.size for v in vals)
        self._assemble(rows + self._trow, cols + self._tcol, vals + [np.ones(N)] * len(self._trow))
        self._osqp = osqp.OSQP()
        self._settings = {
            "eps_abs": as_number("OSQP eps_abs", eps_abs, 0.0),
            "eps_rel": as_number("OSQP eps_rel", eps_rel, 0.0),
            "polishing": bool(polishing),
        }
        self._osqp.setup(
            self._P,
            np.zeros(nv),
            self._Acsc,
            np.zeros(self.m),
            np.zeros(self.m),
            max_iter=int(as_number("OSQP max_iter", max_iter, 1, 1e9)),
            verbose=False,
            **self._settings,
            warm_starting=True,
            adaptive_rho=True,
            scaling=10,
        )
        self._y = None

    def _coupled_rows(self):
        """The state equations' entries of a coupled LTV model: pattern, values per trial.

        x = (dq_1..dq_n, dv_1..dv_n): state s of joint j is row block 2 N j + s N; the
        entries of A_k, B_k are placeholders set by every :meth:`solve`.
        """
        n, N = self.n, self.N
        rows, cols, vals = [], [], []
        k1 = np.arange(1, N)
        for j in range(n):
            for s, ix in ((0, self._iq(j)), (1, self._iv(j))):
                base = 2 * N * j + s * N
                rows += [base + np.arange(N)]
                cols += [ix]
                vals += [np.ones(N)]
                for t in range(2 * n):
                    rows += [base + k1]
                    cols += [(self._iq if t < n else self._iv)(t % n)[k1 - 1]]
                    vals += [np.ones(N - 1)]  # placeholders: set per trial
                for i in range(n):
                    rows += [base + k1]
                    cols += [self._iu(i)[k1 - 1]]
                    vals += [np.ones(N - 1)]  # placeholders: set per trial
        return rows, cols, vals

    def _decoupled_rows(self):
        """The state equations' entries of the per-joint LTI loops (fixed for every trial)."""
        n, N, G = self.n, self.N, self._G
        rows, cols, vals = [], [], []
        k1 = np.arange(1, N)
        for j in range(n):
            F, *_ = closed_loop_filters(self.dt, float(self.kp[j]), float(self.kv[j]))
            iu, iq, iv = self._iu(j), self._iq(j), self._iv(j)
            r0 = 2 * N * j
            for s, (ix, Fr, g) in enumerate(((iq, F[0], G[0]), (iv, F[1], G[1]))):
                base = r0 + s * N
                rows += [base + np.arange(N)]
                cols += [ix]
                vals += [np.ones(N)]
                rows += [base + k1] * 3
                cols += [iq[k1 - 1], iv[k1 - 1], iu[k1 - 1]]
                vals += [np.full(N - 1, -Fr[0]), np.full(N - 1, -Fr[1]), np.full(N - 1, -g)]
        return rows, cols, vals

    def _assemble(self, rows, cols, vals) -> None:
        """The constraint matrix (CSC) and the map from entry order to its data (set in place)."""
        rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        self._colscale = self._s[cols]
        order = sp.csc_matrix(
            (np.arange(1, vals.size + 1, dtype=float), (rows, cols)), shape=(self.m, self.nv)
        )
        self._perm = order.data.astype(np.int64) - 1
        self._Acsc = sp.csc_matrix(
            ((vals * self._colscale)[self._perm], order.indices, order.indptr),
            shape=(self.m, self.nv),
        )
        self._vals = vals

    def _iu(self, j):
        return 3 * self.N * j + np.arange(self.N)

    def _iq(self, j):
        return 3 * self.N * j + self.N + np.arange(self.N)

    def _iv(self, j):
        return 3 * self.N * j + 2 * self.N + np.arange(self.N)

    def _checked_state(self, A, B) -> tuple[np.ndarray, np.ndarray]:
        N, n = self.N, self.n
        A, B = np.asarray(A, float), np.asarray(B, float)
        if A.shape != (N, 2 * n, 2 * n) or B.shape != (N, 2 * n, n):
            raise ExoIlcInputError(
                f"coupled QP needs A ({N}, {2 * n}, {2 * n}) and B ({N}, {2 * n}, {n}), got "
                f"{A.shape}, {B.shape}"
            )
        return A, B

    def _state_values(self, A, B) -> np.ndarray:
        """The equality rows' values of the coupled model, in the order built above."""
        N, n = self.N, self.n
        A, B = self._checked_state(A, B)
        out = []
        for j in range(n):
            for s in (0, 1):
                row = s * n + j
                out.append(np.ones(N))
                out += [-A[: N - 1, row, t] for t in range(2 * n)]
                out += [-B[: N - 1, row, i] for i in range(n)]
        return np.concatenate(out)

    def matrices(self, e, a, tmap: TorqueMap | None, margin: float = 1.0, state=None):
        """The QP data ``(P, p, Acon, lo, hi)`` of one update (sparse P and Acon).

        Parameters
        ----------
        e : (N, n) array
            Last trial's error.
        a : (N, n) array
            Last trial's outer-loop command u_ff + u_fb.
        tmap : TorqueMap or None
            None: no torque rows are active (bounds +-inf).
        margin : float
            Fraction of the limits used.
        state : tuple of (N, 2n, 2n) and (N, 2n, n) arrays, optional
            ``(A, B)`` of the coupled LTV model (required with ``coupled=True``).
        """
        N, n = self.N, self.n
        p = np.zeros(self.nv)
        for j in range(n):
            p[self._iq(j)] = -2.0 * self.q * e[:, j]
        vals = self._vals.copy()
        if self.coupled:
            if state is None:
                raise ExoIlcInputError("a coupled QP needs the state matrices (A, B) of the trial")
            vals[: self._n_eq_nnz] = self._state_values(*state)
        lo = np.zeros(self.m)
        hi = np.zeros(self.m)
        start = self._n_eq_nnz
        gains = (1.0, -self.kp, -self.kv)
        for t, (i, j, kind) in enumerate(self._tkind):
            if tmap is None:
                v = np.full(N, 1.0 if (i == j and kind == 0) else 0.0)
            else:
                v = tmap.A[:, i, j] * (1.0 if kind == 0 else gains[kind][j])
                extra = (None, tmap.dq, tmap.dv)[kind]
                if extra is not None:
                    v = v + extra[:, i, j]
            vals[start + t * N : start + (t + 1) * N] = v
        if tmap is None:
            lo[self.n_eq :], hi[self.n_eq :] = -np.inf, np.inf
        else:
            tau = tmap.torque(a)
            lim = margin * tmap.limit
            lo[self.n_eq :] = (-lim - tau).T.ravel()
            hi[self.n_eq :] = (lim - tau).T.ravel()
        data = (vals * self._colscale)[self._perm]
        Acon = sp.csc_matrix((data, self._Acsc.indices, self._Acsc.indptr), shape=(self.m, self.nv))
        return self._P, p * self._s, Acon, lo, hi, data

    def solve(self, e, a, tmap: TorqueMap | None, margin: float = 1.0, state=None):
        """Solve one update.

        Parameters
        ----------
        e : (N, n) array
            Position errors of the trial just run (rad).
        a : (N, n) array
            The trial's outer-loop command (rad/s^2).
        tmap : TorqueMap or None
            Torque map and limits; None for an unconstrained step.
        margin : float
            Fraction of the limits the predicted torque may use.
        state : tuple (A, B), optional
            The coupled LTV model's matrices (``coupled=True`` only; see :meth:`matrices`).

        Returns
        -------
        du : (N, n) array
            The feedforward change.
        info : dict
            ``x``, ``y`` (primal and dual solution), ``status``, ``iterations``,
            ``predicted_error`` ((N, n), e - dq), and with a torque map the check after the
            solver (:meth:`enforce_limits`): ``limit_excess`` and ``projected_samples``.

        Notes
        -----
        When OSQP does not solve, the step is zero (the last input, rebased on the applied
        torques, is kept); it is checked against the next trial's limits like any other.
        A solved step whose predicted torque is over a limit is solved again at a 100 x
        tighter tolerance with polishing, warm-started where the solver stopped
        (``retried``; ``iterations`` counts both); what is then still over is corrected by
        :meth:`enforce_limits`.
        """
        e, a = np.asarray(e, float), np.asarray(a, float)
        if e.shape != (self.N, self.n) or a.shape != e.shape:
            raise ExoIlcInputError(f"QP is for {self.N} x {self.n} samples, got {e.shape}")
        _, p, _, lo, hi, data = self.matrices(e, a, tmap, margin, state)
        self._osqp.update(q=p, l=lo, u=hi, Ax=data)
        if self._y is not None:
            self._osqp.warm_start(x=np.zeros(self.nv), y=self._y)
        res = self._osqp.solve(raise_error=False)
        iterations, retried = res.info.iter, False
        du = self._step(res)
        predicted = None if tmap is None else self.predicted_torque(du, a, tmap, state)
        if (
            predicted is not None
            and _solved(res)
            and torque_excess(predicted[0], tmap.limit)[0].any()
        ):
            # Over a limit on the model: solved again at a 100 x tighter tolerance, polished,
            # from where the solver stopped; what is still over is corrected below.
            retry = self._tighter(res)
            iterations, retried = iterations + retry.info.iter, True
            if _solved(retry):
                res, du = retry, self._step(retry)
                predicted = self.predicted_torque(du, a, tmap, state)
        status = res.info.status
        # No step rather than an unsolved one (see Notes); the status says what happened.
        self._y = res.y.copy() if _solved(res) else None
        x = res.x * self._s if _solved(res) else np.zeros(self.nv)
        dq = np.stack([x[self._iq(j)] for j in range(self.n)], axis=1)
        info = {
            "solved": "solved" in status,
            "x": x,
            "x_scaled": res.x,
            "y": res.y,
            "status": status,
            "iterations": iterations,
            "retried": retried,
            "predicted_error": e - dq,
            "limit_excess": np.zeros(self.n),
            "projected_samples": np.zeros(self.n, dtype=int),
        }
        if tmap is not None:
            du, check = self.enforce_limits(du, a, tmap, margin, state, predicted)
            info.update(check)
            if check["projected_samples"].any():
                info["predicted_error"] = e - check["dq"]
        return du, info

    def _step(self, res) -> np.ndarray:
        """The feedforward change (N, n) of an OSQP result (zero when it did not solve)."""
        if not _solved(res):
            return np.zeros((self.N, self.n))
        x = res.x * self._s
        return np.stack([x[self._iu(j)] for j in range(self.n)], axis=1)

    def _tighter(self, res):
        """OSQP again from ``res``, tolerances 100 x tighter and polished; settings restored."""
        tight = {
            "eps_abs": self._settings["eps_abs"] / 100,
            "eps_rel": self._settings["eps_rel"] / 100,
        }
        self._osqp.update_settings(**tight, polishing=True)
        self._osqp.warm_start(x=res.x, y=res.y)
        try:
            return self._osqp.solve(raise_error=False)
        finally:
            self._osqp.update_settings(**self._settings)

    def state_matrices(self, state=None) -> tuple[np.ndarray, np.ndarray]:
        """The model's state equations ``x[k+1] = Phi_k x[k] + Gamma_k du[k]``, ``x[0] = 0``.

        The same model the QP's equality rows hold, with the state ``x = (dq_1..dq_n,
        dv_1..dv_n)``: the per-joint PD-closed loops (:func:`closed_loop_filters`, fixed) or,
        with ``coupled=True``, the coupled LTV model handed in.

        Parameters
        ----------
        state : tuple (A, B), optional
            The coupled model's ``(N, 2n, 2n)`` and ``(N, 2n, n)`` matrices (required with
            ``coupled=True``, ignored otherwise).

        Returns
        -------
        Phi : (N, 2n, 2n) array
        Gamma : (N, 2n, n) array
            Read-only views when the model is time-invariant.
        """
        N, n = self.N, self.n
        if self.coupled:
            if state is None:
                raise ExoIlcInputError("a coupled QP needs the state matrices (A, B) of the trial")
            return self._checked_state(*state)
        phi, gam = np.zeros((2 * n, 2 * n)), np.zeros((2 * n, n))
        for j in range(n):
            F, *_ = closed_loop_filters(self.dt, float(self.kp[j]), float(self.kv[j]))
            ix = (j, n + j)
            phi[np.ix_(ix, ix)] = F
            gam[ix, j] = self._G
        return (
            np.broadcast_to(phi, (N, 2 * n, 2 * n)),
            np.broadcast_to(gam, (N, 2 * n, n)),
        )

    def _torque_rows(self, tmap: TorqueMap) -> np.ndarray:
        """(N, n, 2n): d tau_k / d x_k of the torque rows (the feedback and the state terms)."""
        gains = (-self.kp, -self.kv)
        extra = (tmap.dq, tmap.dv)
        parts = []
        for g, d in zip(gains, extra, strict=True):
            part = tmap.A * g[None, None, :]
            parts.append(part if d is None else part + d)
        return np.concatenate(parts, axis=2)

    def predicted_torque(self, du, a, tmap: TorqueMap, state=None) -> tuple[np.ndarray, ...]:
        """The next trial's torque the model predicts for a step, and the states it passes.

        ``tau_k = tmap.torque(a)_k + A_k (du_k - Kp dq_k - Kv dv_k) + Jq_k dq_k + Jv_k dv_k``
        with ``(dq, dv)`` the step simulated through :meth:`state_matrices` (the QP's torque
        rows evaluated at the model's own states, not at the solver's variables).

        Parameters
        ----------
        du : (N, n) array
            The feedforward change (rad/s^2).
        a : (N, n) array
            The trial's outer-loop command (rad/s^2).
        tmap : TorqueMap
        state : tuple (A, B), optional
            The coupled model's matrices (``coupled=True``).

        Returns
        -------
        tau : (N, n) array
            N m.
        x : (N, 2n) array
            The states ``(dq, dv)`` along the step.
        """
        du = np.asarray(du, float)
        phi, gam = self.state_matrices(state)
        x = np.zeros((self.N, 2 * self.n))
        for k in range(self.N - 1):
            x[k + 1] = phi[k] @ x[k] + gam[k] @ du[k]
        S = self._torque_rows(tmap)
        tau = tmap.torque(a) + np.einsum("kij,kj->ki", tmap.A, du) + np.einsum("kij,kj->ki", S, x)
        return tau, x

    def enforce_limits(
        self, du, a, tmap: TorqueMap, margin: float = 1.0, state=None, predicted=None
    ):
        """The step, made feasible when the model predicts a torque over a limit.

        The check: the step's predicted torque (:meth:`predicted_torque`) against the limits
        themselves. A step within them is returned unchanged (the margin is room for the
        re-linearization error, not a limit). A step over them is made feasible sample by
        sample, in time order from the first sample over ``margin`` times the limits: at
        each sample the states are those of the corrected past, and where the torque leaves
        ``margin`` times the limits the step's input there is moved, in the torque metric,
        the least that brings it back (``du_k += A_k^-1 (clip(tau_k) - tau_k)``; A_k is
        positive definite, so every torque is reachable at its own sample). The result is
        within the limits on the model at every sample.

        Parameters
        ----------
        du : (N, n) array
            The solver's feedforward change (rad/s^2).
        a : (N, n) array
            The trial's outer-loop command (rad/s^2).
        tmap : TorqueMap
        margin : float in (0, 1]
            Fraction of the limits a corrected sample is brought back to.
        state : tuple (A, B), optional
            The coupled model's matrices (``coupled=True``).
        predicted : tuple of (N, n) and (N, 2n) arrays, optional
            :meth:`predicted_torque` of ``du`` when the caller has it already.

        Returns
        -------
        du : (N, n) array
            The step (a new array when corrected).
        info : dict
            ``limit_excess`` ((n,), the largest excess of the solver's step over the limits,
            N m), ``projected_samples`` ((n,), samples corrected per joint) and ``dq``
            ((N, n), the predicted position change of the returned step).
        """
        tau, x = self.predicted_torque(du, a, tmap, state) if predicted is None else predicted
        samples, worst = torque_excess(tau, tmap.limit)
        n = self.n
        done = np.zeros(n, dtype=int)
        if not samples.any():
            return du, {"limit_excess": worst, "projected_samples": done, "dq": x[:, :n]}
        bound = min(float(margin), 1.0 - LIMIT_RTOL) * tmap.limit
        outside = np.abs(tau) > bound
        outside |= ~np.isfinite(tau)
        k0 = int(np.flatnonzero(outside.any(axis=1))[0])
        phi, gam = self.state_matrices(state)
        S = self._torque_rows(tmap)
        base = tmap.torque(a)
        given, tau_given = np.asarray(du, float), tau
        du = np.array(du, float, copy=True)
        x = x.copy()
        with np.errstate(over="ignore", invalid="ignore"):
            for k in range(k0, self.N):
                if k > k0:
                    x[k] = phi[k - 1] @ x[k - 1] + gam[k - 1] @ du[k - 1]
                t = base[k] + tmap.A[k] @ du[k] + S[k] @ x[k]
                over = np.abs(t) > bound[k]
                if over.any():
                    du[k] += np.linalg.solve(tmap.A[k], np.clip(t, -bound[k], bound[k]) - t)
                    done += over
        sane = np.all(np.isfinite(du)) and np.all(np.isfinite(x))
        if sane and np.abs(x[:, :n]).max() <= MAX_STEP_DQ:
            return du, {"limit_excess": worst, "projected_samples": done, "dq": x[:, :n]}
        # The correction ran away (its states grow without bound, as when the limits fall
        # below what the last trial needed): the solver's step, scaled back until its
        # predicted torque is within the limits, instead.
        alpha = feasible_scale(base, tau_given, bound)
        info = {"limit_excess": worst, "projected_samples": done, "step_scale": alpha}
        return alpha * given, {
            **info,
            "dq": alpha * self.predicted_torque(given, a, tmap, state)[1][:, :n],
        }
