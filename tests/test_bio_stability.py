"""Section 4.1: eq. (4.2) for a2 (Table 4.1), linearisation, the impulse runs of Fig. 4.2."""

import math

import numpy as np
import pytest

from design.bio.stability import (
    LoadedElbow,
    StabilityConfig,
    linearise,
    solve_a2,
    stability_analysis,
)
from design.muscle.model import elbow
from sysid.errors import WorkbenchError


@pytest.fixture(scope="module")
def analysis():
    return stability_analysis()


def test_a2_next_to_table_4_1(analysis):
    """Table 4.1 prints a2 = 0.21 (a1 = 0) and 0.98 (a1 = 1) to two digits; with our sign
    convention (loads act on the lever, M_L adds inertia only) a2 = 0.2036 and 0.9675, within
    0.013 of the printed values: tolerance 0.015."""
    t = analysis.table_4_1()
    assert t["a2_low"] == pytest.approx(0.21, abs=0.015)
    assert t["a2_high"] == pytest.approx(0.98, abs=0.015)
    assert (t["a2_low_thesis"], t["a2_high_thesis"]) == (0.21, 0.98)


def test_a2_is_an_equilibrium_of_eq_2_11():
    """The solved a2 makes the right-hand side vanish at (alpha*, 0), checked with the
    MuscleSet (not the linearised form used to solve)."""
    s = LoadedElbow()
    e = elbow()
    for a1 in (0.0, 0.5, 1.0):
        a2 = solve_a2(a1, system=s)
        tau = float(e.net_torque(-0.4, 0.0, [a1, a2]))
        g = e.M * e.g * 0.5 * e.l * math.sin(-0.4)
        assert tau + g + (-15.0 * 0.35) == pytest.approx(0.0, abs=1e-9)


def test_printed_signs_have_no_solution():
    """With eq. (2.11)'s printed minus signs (loads reversed) no a2 in [0, 1] holds alpha*."""
    s = LoadedElbow(config=StabilityConfig(F_L=15.0))  # F_L l flips sign
    with pytest.raises(WorkbenchError, match="outside"):
        s.mgd = -s.mgd
        solve_a2(0.0, system=s)


def test_linearisation_stable_and_stiffer_with_coactivation(analysis):
    low, high = (r.linearisation for r in analysis.runs)
    assert low.stable and high.stable
    # eigenvalues of [[0, 1], [(-K + m g d cos a)/J, -B/J]]: check the trace and determinant
    s = LoadedElbow()
    for lin in (low, high):
        ev = np.array(lin.eigenvalues_plus)
        assert ev.sum().real == pytest.approx(-lin.viscosity_plus / s.J, rel=1e-9)
        det = (lin.stiffness - s.mgd * math.cos(-0.4)) / s.J
        assert np.prod(ev).real == pytest.approx(det, rel=1e-9)
    assert high.stiffness > 5 * low.stiffness


def test_fig_4_2_claims(analysis):
    for c in analysis.claims:
        assert c.holds, c.to_dict()
    low, high = analysis.runs
    assert high.max_deviation_after_impulse < 0.1 * low.max_deviation_after_impulse


def test_linearise_direct():
    lin = linearise(1.0, 0.9675, system=LoadedElbow())
    assert lin.viscosity_plus > 0 and lin.viscosity_minus > 0
