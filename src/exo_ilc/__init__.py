"""exo-ilc: dynamics and iterative learning control of upper-limb rehabilitation exoskeletons.

The names a notebook needs are available from the package itself, imported on first use (so
``import exo_ilc`` stays cheap: it loads neither NumPy nor Pinocchio):

* scenarios: :func:`load_scenario`, :class:`Scenario`, :class:`Reference`, and the one run
  assembly :func:`setup_run` (:class:`RunSetup`);
* the arm: :func:`paper_arm`, :func:`arm_from_anthropometry`, :func:`default_urdf`,
  :class:`ArmModel` with :func:`mass_matrix`, :func:`nonlinear_effects`, :func:`gravity`,
  :func:`forward_dynamics`, :func:`inverse_dynamics`, :func:`inverse_dynamics_along`,
  :func:`computed_torque` (Pinocchio), :func:`build_models` (any serial-chain URDF),
  and :class:`RodriguesModel` (the paper's eq. 1-5);
* the laws: :class:`SgnPDD2` (the paper's) and :class:`SgnPDD2Options`, :class:`PType`,
  :class:`PDType`, :class:`PDD2`, :class:`QFiltered`, :class:`NoLearning`,
  :class:`NormOptimal`, :class:`Gradient`, :class:`InverseModel`, the interface
  :class:`TrialData`, :class:`PDFeedback`, :class:`LearningLaw`, and the registry
  :func:`make_law`, :data:`LAWS`, :class:`LawContext`;
* the plants :class:`LinearizedPlant`, :class:`NonlinearPlant` and the learning loop
  :func:`run_learning` (:class:`LearningRun`).

Examples
--------
>>> import exo_ilc
>>> scenario = exo_ilc.load_scenario()
>>> scenario.iterations, "sgn_pdd2" in exo_ilc.LAWS
(100, True)
"""

from __future__ import annotations

import importlib

#: The package version: the one place it is written (pyproject.toml reads it from here).
__version__ = "0.1.0"

_EXPORTS = {
    "exo_ilc.config.scenario": ("load_scenario", "Scenario"),
    "exo_ilc.sim.setup": ("setup_run", "RunSetup"),
    "exo_ilc.reference": ("Reference",),
    "exo_ilc.arm": ("paper_arm", "arm_from_anthropometry", "ArmParameters"),
    "exo_ilc.urdf": ("default_urdf", "load_urdf", "write_arm_urdf", "build_models"),
    "exo_ilc.dynamics.rigid_body": (
        "ArmModel",
        "inverse_dynamics_along",
        "mass_matrix",
        "nonlinear_effects",
        "gravity",
        "forward_dynamics",
        "inverse_dynamics",
        "computed_torque",
    ),
    "exo_ilc.dynamics.rodrigues": ("RodriguesModel",),
    "exo_ilc.control.base": ("TrialData", "PDFeedback", "LearningLaw", "LearningUpdate"),
    "exo_ilc.control.sgn_pdd2": ("SgnPDD2", "SgnPDD2Options"),
    "exo_ilc.control.laws": ("NoLearning", "PType", "PDType", "PDD2", "QFiltered"),
    "exo_ilc.control.model_based": ("NormOptimal", "Gradient", "InverseModel"),
    "exo_ilc.control.registry": ("make_law", "LAWS", "LINEAR_LAWS", "LawContext"),
    "exo_ilc.sim.linearized": ("LinearizedPlant",),
    "exo_ilc.sim.nonlinear": ("NonlinearPlant",),
    "exo_ilc.sim.learning": ("run_learning", "LearningRun"),
    "exo_ilc.errors": ("ExoIlcInputError",),
}
_HOME = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = ["__version__", *_HOME]


def __getattr__(name: str):
    """Import a curated name from its home module on first use (PEP 562)."""
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module 'exo_ilc' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_HOME})
