"""Fig. 4.9 on the elbow model: the claims of Section 4.3 with numbers."""

import json

import pytest

from design.bio.elbow import simulate_fig_4_9
from sysid.errors import WorkbenchError


@pytest.fixture(scope="module")
def fig():
    return simulate_fig_4_9()


def test_fig_4_9_claims_hold(fig):
    for c in fig.claims:
        assert c.holds, c.to_dict()


def test_fig_4_9_adaptation_numbers(fig):
    """The adaptive stiffness under the fast load (40 rad/s) is more than twice the one under
    the slow load (4 rad/s); before any load (hold at -0.3 rad, 6-8 s) the stiffness is at its
    3 N·m/rad reference within 1 % (the PI has an integrator)."""
    s = fig.fig_4_9()
    assert s["stiffness_fast_load_mean"] > 2 * s["stiffness_slow_load_mean"]
    assert s["stiffness_reference"] == 3.0
    assert fig.phase_means.hold.k_comp == pytest.approx(3.0, rel=0.01)
    assert s["stiffness_collision_mean"] > 2 * s["stiffness_reference"]


def test_fig_4_9_result_is_json(fig):
    d = fig.to_dict()
    json.dumps(d)
    assert d["figure"] == "Fig. 4.9"
    assert d["integrator"]["step_s"] == 1e-3
    assert all(len(s["t"]) <= 400 for s in d["series"])


@pytest.mark.slow  # tens of seconds of CPU (issue 23: the fast inner loop)
def test_window_unit_sensitivity_orders_the_readings():
    """The adaptive term scales with the time unit of eq. (4.8): the fast-load stiffness grows
    from the seconds reading to the degree-equivalent (57.3x) to the milliseconds reading
    (1000x), and with seconds the slow-load stiffness is the reference within 1 %."""
    from design.bio.elbow import window_unit_sensitivity

    s = window_unit_sensitivity()
    ms, sec, deg = (s[k] for k in ("milliseconds (default)", "seconds",
                                   "seconds, e_alpha in degrees"))
    assert sec.stiffness_fast_load_mean < deg.stiffness_fast_load_mean \
        < ms.stiffness_fast_load_mean
    assert sec.stiffness_slow_load_mean == pytest.approx(3.0, rel=0.01)


@pytest.mark.slow  # eight 20-s elbow runs, ~2 s CPU
def test_readings_going_on_from_the_first_equal_their_own_runs(fig):
    """fig_4_9_readings runs the other readings of eq. (4.8) from the default reading's state
    at its first GTO step (2 s): each equals its own full run bit for bit (its JSON, every
    series point and claim), the first is Fig. 4.9 itself, and ``done`` gives the same."""
    from dataclasses import replace

    from design.bio.controller import BioGains
    from design.bio.elbow import WINDOW_READINGS, fig_4_9_readings, window_unit_sensitivity

    runs = dict(fig_4_9_readings())
    assert list(runs) == list(WINDOW_READINGS)
    assert json.dumps(runs["milliseconds (default)"].to_dict()) == json.dumps(fig.to_dict())
    own = simulate_fig_4_9(gains=replace(BioGains(), window_time_unit_s=1.0))
    assert json.dumps(runs["seconds"].to_dict()) == json.dumps(own.to_dict())
    # the readings differ after the branch (a copy of the first would pass above)
    assert runs["seconds"].phase_means.fast_load.k_comp != fig.phase_means.fast_load.k_comp
    assert window_unit_sensitivity(done=fig) == window_unit_sensitivity()


def test_controller_branch_keeps_the_state_and_needs_the_window():
    from design.bio.controller import BioController, BioGains
    from design.muscle.model import elbow

    a = BioController(elbow(), dt=1e-3, alpha_ref=-0.3, k_ref=3.0)
    for i in range(700):   # more samples than the 500-sample window
        a.step(i * 1e-3, -0.3 + 0.01 * (i % 7), 0.0, 0.0)
    b = a.branch(BioGains(window_time_unit_s=1.0))
    assert (b._win_sum, list(b._win), b._z, b._e_prev) == (a._win_sum, list(a._win), a._z,
                                                          a._e_prev)
    b.step(0.7, -0.2, 0.0, 1.0)
    assert len(a._win) == 500 and list(a._win) != list(b._win)   # its own window
    with pytest.raises(WorkbenchError, match="same window_s"):
        a.branch(BioGains(window_s=0.25))
