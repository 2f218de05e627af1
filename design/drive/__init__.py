"""The drive's loop design and verdicts (thesis Section 5.3): the first of the three domains of
:mod:`design`, beside the virtual muscles (:mod:`design.muscle`) and the bio-inspired control
(:mod:`design.bio`).

Modules, from the plant up:

* :mod:`design.drive.plant`          plants and closed loops of the cascade from a DriveModel
* :mod:`design.drive.realisation`    well-conditioned state-space realisations
* :mod:`design.drive.specs`          the loop specs (``[design.<loop>]`` tables)
* :mod:`design.drive.sampled`        ZOH, speed estimate, delay, THE discrete PI and ECM
* :mod:`design.drive.siso`           a SISO loop in factored form, its frequency machinery
* :mod:`design.drive.crossings`      every crossing of a level (certified bracketing + Brent)
* :mod:`design.drive.stepmetrics`    overshoot and settling time of a stable closed loop
* :mod:`design.drive.stability`      the loop verdict: poles first, every crossing, margins
* :mod:`design.drive.speccheck`      one spec check: required, achieved, pass or fail
* :mod:`design.drive.routh`          Routh–Hurwitz tables
* :mod:`design.drive.routh_region`   the PI stability region in (k, i)
* :mod:`design.drive.rootlocus`      root-locus branches by continuation, forbidden region
* :mod:`design.drive.responses`      frequency and step responses, the stored curves
* :mod:`design.drive.loopresult`     one loop's result as design.json stores it
* :mod:`design.drive.loops`          speed and torque PI: design and verdicts (eqs. 5.10, 5.11)
* :mod:`design.drive.multirate`      the sampled cascade with its position loop
* :mod:`design.drive.position`       the position PD grid (eq. 5.12)
* :mod:`design.drive.rigid`          the loops of a rigid axis
* :mod:`design.drive.passivity`      positive realness of a one-port
* :mod:`design.drive.impedance`      output impedance and its passivity (eqs. 5.14-5.16)
* :mod:`design.drive.friction_linearisation`  the selected friction at the stated operating point
* :mod:`design.drive.artifacts`      design.json's and checks.json's types
* :mod:`design.drive.robust`         the verdicts under the identification's uncertainty

May import: :mod:`sysid` and this subpackage; never :mod:`design.muscle`, :mod:`design.bio`,
:mod:`reports` or :mod:`jointlab`.
"""
