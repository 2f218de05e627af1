"""A tiny math namespace that is either numpy or casadi.

Every muscle curve in :mod:`design.muscle.curves` is written once, against an ``ops`` object,
and evaluated by numpy (vectorised arrays) or casadi (symbolic ``SX``/``MX`` expressions for
automatic derivatives and NLPs). This keeps one definition of each curve (eqs. 2.2-2.10, 2.27).

May import: casadi and numpy only (every curve module imports it).
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class NumpyOps:
    """numpy implementation of the namespace (elementwise, broadcasting)."""

    name = "numpy"

    @staticmethod
    def where(cond, a, b):
        return np.where(cond, a, b)

    @staticmethod
    def and_(a, b):
        return np.logical_and(a, b)

    exp = staticmethod(np.exp)
    abs = staticmethod(np.abs)
    sqrt = staticmethod(np.sqrt)
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    maximum = staticmethod(np.maximum)
    minimum = staticmethod(np.minimum)

    @staticmethod
    def asarray(x):
        return np.asarray(x, dtype=float)


class CasadiOps:
    """casadi implementation of the namespace (symbolic, differentiable)."""

    name = "casadi"

    @staticmethod
    def where(cond, a, b):
        return ca.if_else(cond, a, b)

    @staticmethod
    def and_(a, b):
        return ca.logic_and(a, b)

    exp = staticmethod(ca.exp)
    abs = staticmethod(ca.fabs)
    sqrt = staticmethod(ca.sqrt)
    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)
    maximum = staticmethod(ca.fmax)
    minimum = staticmethod(ca.fmin)

    @staticmethod
    def asarray(x):
        return x


NP = NumpyOps()
CA = CasadiOps()


def smooth_pos(x, eps, ops=NP):
    """Smooth lower bound of ``max(0, x)``: ``(x + sqrt(x^2 + eps^2) - eps) / 2``.

    It is C-infinity, never exceeds ``max(0, x)`` and differs from it by at most ``eps / 2``
    (used for the explicit smoothing of the Section 3.3 NLP; ``eps`` is its smoothing parameter).
    """
    return 0.5 * (x + ops.sqrt(x * x + eps * eps) - eps)
