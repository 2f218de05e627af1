"""Bio-inspired control of antagonistic virtual muscles (thesis Sections 3.2, 3.4, Chapter 4,
Sections 5.3.3-5.4).

Modules:

* :mod:`design.bio.common`           result pieces shared by every study (series, claims, RK4)
* :mod:`design.bio.fastmuscle`       scalar two-muscle model for per-step simulation loops
* :mod:`design.bio.clamped`          the clamped joint: setups, algebraic loop, activation
  distributions, inverse model, batched simulation, the run record (Sections 3.2, 3.4)
* :mod:`design.bio.torque_stiffness` P/PI torque/stiffness control and the node controller
  (Figs. 3.2, 3.3, 3.8, 3.9) and the whole Chapter 3 study
* :mod:`design.bio.strategies`       the strategies on the optimal setup (Figs. 3.13, 3.17)
* :mod:`design.bio.stability`        equilibrium, linearisation and the impulse runs (Section 4.1)
* :mod:`design.bio.controller`       the bio-inspired position/stiffness controller (eqs. 4.3-4.10)
* :mod:`design.bio.elbow`            the Fig. 4.9 scenario on the elbow model
* :mod:`design.bio.drive`            the controller on the drive twin (Figs. 5.16-5.22)
* :mod:`design.bio.impedance`        impedance envelopes, PD against bio-inspired (Fig. 5.14)
* :mod:`design.bio.analysis`         every study above in one :class:`BioAnalysis`
* :mod:`design.bio.artifact`         ``muscle.json``'s type, :class:`MuscleArtifact`

Dependencies point down the list (``artifact`` → ``analysis`` → the studies → ``common``);
:mod:`design.bio` may import :mod:`design.muscle`, never the other way round. The conventions and
every ambiguity resolved are in ``docs/bio_control.md``.
"""
