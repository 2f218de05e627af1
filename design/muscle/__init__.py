"""Virtual muscles (thesis Chapters 2 and 3): Hill-type muscles on a pulley joint, stiffness and
viscosity (closed forms and casadi autodiff), regions and stiffness nodes, the spline of the
Gaussian force-length curve, and the four-muscle optimal setup NLP.

Public entry points::

    from design.muscle import Muscle, MuscleSet, elbow, four_muscle_setup, two_muscle_setup
    from design.muscle import QuadraticCurve, GaussianCurve, SplineCurve
    from design.muscle.config import load_muscle_config, default_muscle_config_path
    from design.muscle.analysis import run_muscle_analyses

May import: the modules of :mod:`design.muscle` it re-exports as the package's entry points.
"""

from design.muscle.curves import GaussianCurve, QuadraticCurve, SplineCurve
from design.muscle.model import (
    Muscle,
    MuscleSet,
    SymbolicJoint,
    elbow,
    evaluate_symbolic,
    four_muscle_setup,
    two_muscle_setup,
)

__all__ = ["GaussianCurve", "Muscle", "MuscleSet", "QuadraticCurve", "SplineCurve",
           "SymbolicJoint", "elbow", "evaluate_symbolic", "four_muscle_setup",
           "two_muscle_setup"]
