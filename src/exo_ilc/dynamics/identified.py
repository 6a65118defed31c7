"""What one identification leaves (:class:`Identification`) and how it names what it could not fit.

A parameter the data do not determine is one of three kinds, told apart on the scaled
regressor of the residuals fitted (its columns: the effect of each parameter on the fitted
accelerations):

* **no effect** -- its column is zero: the parameter changes nothing in the dynamics of the
  motions seen (on the paper's arm the upper arm's mass: it turns about a fixed point);
* **not separately identifiable** -- its column is not zero but a linear combination of the
  other columns: only combinations of it with others are determined (the parameters named
  are a basis of the complement, chosen by QR with column pivoting);
* **excited too weakly** -- identifiable in principle, but its standard error exceeds the
  tolerance (too short, too still or too noisy a trial).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from exo_ilc.dynamics.inertia import PARAMETER_NAMES

__all__ = ["Identification", "Unidentified", "unidentified_parameters"]


@dataclass(frozen=True)
class Identification:
    """What one identification leaves: estimate, residual, uncertainty, excitation.

    Attributes
    ----------
    model : pinocchio.Model
        The nominal model with the identified inertias.
    body_names : tuple of str
        Names of the identified bodies (those of non-zero prior mass).
    parameters, prior, standard_errors : (nb, 10) arrays
        Dynamic parameters (:data:`PARAMETER_NAMES`) per identified body: estimate, prior
        and standard error (from the Gauss-Newton covariance, prior rows included).
    estimable : (nb, 10) bool array
        Parameters the data determine (base-parameter pivot above the rank tolerance and
        standard error below ``max_relative_error`` of the scale).
    rank : int
        Numerical rank of the scaled regressor of the residuals fitted.
    residual_rms : float
        RMS of the fitted acceleration residuals (rad/s^2) at the estimate.
    relative_residual : float
        ``residual_rms`` over the RMS of the acceleration signal they are fitted against.
    eta : (N, n) array
        The acceleration the identified model leaves unexplained on the last trial,
        ``qdd - FD(q, qd, tau)`` (rad/s^2): the repeating disturbance plus the model error.
    trials : int
        Trials used.
    messages : tuple of str
        What could not be estimated, and why.
    length_joints : tuple of str
        Joints whose placement (the length of the segment before them) is identified.
    length_factors, length_standard_errors : (nk,) arrays
        Identified length factors (patient / nominal) and their standard errors.
    length_estimable : (nk,) bool array
    prior_relative_residual : float
        ``relative_residual`` of the prior (nominal) model on the same rows: how much of the
        differences between trials the identified arm explains beyond it (0 for one trial).
    joint_parameter_names : tuple of str
        The joint-model parameters (``part:joint.term``,
        :mod:`exo_ilc.dynamics.joint_models`), empty without a joint model.
    joint_parameters, joint_standard_errors : (nj,) arrays
        Their estimates (N m per unit column) and standard errors.
    explained : dict
        Share of the prior's mean-square residual each part removes, measured on the fitted
        rows: ``"inertia"`` (the fit with the joint model off, against the prior), every
        joint-model part (the fit without that part, against the full fit) and
        ``"unexplained"`` (what the full fit leaves). Empty when nothing was fitted.
    excluded : int
        Trials offered to the identification but not accepted (never fitted).
    """

    model: pin.Model
    body_names: tuple[str, ...]
    parameters: np.ndarray
    prior: np.ndarray
    standard_errors: np.ndarray
    estimable: np.ndarray
    rank: int
    residual_rms: float
    relative_residual: float
    eta: np.ndarray
    trials: int
    messages: tuple[str, ...] = ()
    length_joints: tuple[str, ...] = ()
    length_factors: np.ndarray = field(default_factory=lambda: np.zeros(0))
    length_standard_errors: np.ndarray = field(default_factory=lambda: np.zeros(0))
    length_estimable: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    prior_relative_residual: float = float("nan")
    joint_parameter_names: tuple[str, ...] = ()
    joint_parameters: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint_standard_errors: np.ndarray = field(default_factory=lambda: np.zeros(0))
    explained: dict = field(default_factory=dict)
    excluded: int = 0

    @property
    def not_estimable(self) -> tuple[str, ...]:
        """Names of the parameters the data do not determine.

        Each is ``body.parameter`` or ``joint.log_length``.
        """
        inertial = tuple(
            f"{b}.{PARAMETER_NAMES[i]}"
            for bi, b in enumerate(self.body_names)
            for i in range(10)
            if not self.estimable[bi, i]
        )
        return inertial + tuple(
            f"{j}.log_length"
            for j, ok in zip(self.length_joints, self.length_estimable, strict=True)
            if not ok
        )

    def table(self) -> list[dict]:
        """Rows (body, parameter, prior, estimate, standard error, estimable)."""
        rows = []
        for bi, b in enumerate(self.body_names):
            for i, p in enumerate(PARAMETER_NAMES):
                rows.append(
                    {
                        "body": b,
                        "parameter": p,
                        "prior": float(self.prior[bi, i]),
                        "estimate": float(self.parameters[bi, i]),
                        "standard_error": float(self.standard_errors[bi, i]),
                        "estimable": bool(self.estimable[bi, i]),
                    }
                )
        return rows


@dataclass(frozen=True)
class Unidentified:
    """The parameters the data do not determine, by kind (see the module notes).

    Attributes
    ----------
    no_effect : tuple of str
        Zero regressor column.
    dependent : tuple of str
        Non-zero column, linearly dependent on the others.
    weak : tuple of str
        Identifiable, but excited too weakly for the noise.
    total : int
        Number of parameters fitted.
    """

    no_effect: tuple[str, ...] = ()
    dependent: tuple[str, ...] = ()
    weak: tuple[str, ...] = ()
    total: int = 0

    def messages(self) -> list[str]:
        """One line per kind that has parameters, naming them."""
        p, out = self.total, []
        if self.no_effect:
            out.append(
                f"{len(self.no_effect)} of {p} parameters have no effect on the dynamics of "
                "these motions (zero regressor column; left to the prior and physical "
                "consistency): " + ", ".join(self.no_effect)
            )
        if self.dependent:
            out.append(
                f"{len(self.dependent)} of {p} parameters are not separately identifiable "
                "from these motions (their effect is a linear combination of the others'; only "
                "the combinations are determined; left to the prior and physical "
                "consistency): " + ", ".join(self.dependent)
            )
        if self.weak:
            out.append(
                f"the trials excite {len(self.weak)} of {p} parameters too weakly for the "
                "noise (too short, too still or too noisy; held at the prior): "
                + ", ".join(self.weak)
            )
        return out


def unidentified_parameters(
    Gs: np.ndarray, pivots, rank: int, n_good: int, names, tolerance: float
) -> Unidentified:
    """Name the parameters beyond the estimable basis, by kind.

    Parameters
    ----------
    Gs : (rows, p) array
        The scaled regressor of the residuals fitted.
    pivots : (p,) int array
        Column order of a QR factorization of ``Gs`` with column pivoting.
    rank : int
        Numerical rank of ``Gs``.
    n_good : int
        Leading pivots that are estimable (the rest of the first ``rank`` are weak).
    names : sequence of str
        Parameter names, one per column.
    tolerance : float
        Relative tolerance: a column whose norm is at most ``tolerance`` times the largest
        singular value of ``Gs`` counts as zero.

    Returns
    -------
    Unidentified
    """
    norms = np.linalg.norm(Gs, axis=0)
    top = float(np.linalg.norm(Gs, 2)) if Gs.size else 0.0
    beyond = [int(j) for j in pivots[rank:]]
    return Unidentified(
        no_effect=tuple(names[j] for j in beyond if norms[j] <= tolerance * top),
        dependent=tuple(names[j] for j in beyond if norms[j] > tolerance * top),
        weak=tuple(names[j] for j in pivots[n_good:rank]),
        total=len(names),
    )
