"""The engines that run one trial of the nonlinear closed loop, all with one signature.

An engine is a function ``engine(nominal, patient, w, kp, kv, eta, tau_patient, limit, q0,
qd0, dt, max_q, max_qd)`` returning ``(q, qd, qdd, u, v, saturated, bad, saturated_samples)``
(see :func:`exo_ilc.sim.engines.reference.reference_trial`):

* :func:`~exo_ilc.dynamics.compiled.trial.trial_counted` -- the compiled (numba) engine, on
  packed models (``engine="compiled"`` of :class:`~exo_ilc.sim.nonlinear.NonlinearPlant`);
* :func:`~exo_ilc.sim.engines.pinocchio.pinocchio_trial` -- a Python loop of Pinocchio RNEA
  and ABA calls, unrolled for speed (``engine="pinocchio"``);
* :func:`~exo_ilc.sim.engines.reference.reference_trial` -- the plain reference the other two
  are tested against: per-state Pinocchio calls and a textbook RK4, written for reading.
"""
