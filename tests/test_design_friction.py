"""The design uses the friction model identification selected (issue 13), linearised at the
stated operating point of Section 5.3.1 (the speed step of Fig. 5.12, 30 rad/s).

A plateau table (format = "plateaus") made from a known friction model is identified with a
forced ``select``; ``jointlab design`` must then carry that model in design.json's
``drive.friction``, record its linearisation (``friction_linearisation``) and show it in the
report. The slope is checked against a central difference of the model's own torque (an
independent evaluation), the offset against the model's Coulomb levels.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from design.drive.friction_linearisation import (
    FrictionLinearisation,
    linearise,
)
from jointlab.cli import main
from reports.sections import fmt
from sysid.errors import ProjectError
from sysid.friction_models import (
    CoulombViscousFriction,
    StribeckFriction,
    ViscousFriction,
    friction_from_dict,
)
from sysid.identified import IdentifiedArtifact

OMEGA_OP = 30.0   # [design.speed].speed_step_rad_s default: Fig. 5.12's step


class _Asym:
    """A direction-dependent eq. (5.9): the truth the plateau table is made from."""

    def __init__(self, F_vd_pos, F_vs_pos, F_vd_neg, F_vs_neg):
        self.p = dict(F_vd_pos=F_vd_pos, F_vs_pos=F_vs_pos, F_vd_neg=F_vd_neg, F_vs_neg=F_vs_neg)

    def torque(self, w):
        w = np.asarray(w, float)
        return np.where(w > 0, self.p["F_vd_pos"] * w + self.p["F_vs_pos"],
                        self.p["F_vd_neg"] * w - self.p["F_vs_neg"])


TRUTH = {
    "stribeck": StribeckFriction(F_vd=1.5e-4, F_vs=3.6e-3, F_s=6.0e-3, omega_s=3.0),
    "coulomb_viscous_asym": _Asym(1.2e-4, 4.4e-3, 2.0e-4, 2.6e-3),
    "coulomb_viscous": CoulombViscousFriction(F_vd=1.49e-4, F_vs=3.65e-3),
}


def _project(tmp_path, select: str):
    w = np.concatenate([np.geomspace(0.5, 300, 16), -np.geomspace(0.5, 300, 16)])
    rng = np.random.default_rng(7)
    tau = TRUTH[select].torque(w) + 2e-5 * rng.standard_normal(w.size)
    pd.DataFrame({"w_mean_rad_s": w, "tau_mean_Nm": tau, "w_std_rad_s": 0.01,
                  "tau_std_Nm": 1e-4, "n_samples": 1000}).to_csv(tmp_path / "m.csv",
                                                                 index=False)
    f = tmp_path / "p.toml"
    f.write_text(f'name = "fr"\n[drive]\ngear_ratio = 100\n[experiments.fr]\n'
                 f'kind = "friction_steps"\nformat = "plateaus"\nfile = "m.csv"\n'
                 f'select = "{select}"\n', encoding="utf-8")
    return f


@pytest.fixture(scope="module")
def designs(tmp_path_factory):
    """design.json, identified.json and report.html for each of the three selections."""
    out = {}
    for select in TRUTH:
        tmp = tmp_path_factory.mktemp(select)
        f = _project(tmp, select)
        for verb in ("identify", "design", "report"):
            assert main([verb, str(f), "--out", str(tmp / "o")]) == 0
        out[select] = tuple(
            json.loads((tmp / "o" / n).read_text()) for n in ("design.json", "identified.json")
        ) + ((tmp / "o" / "report.html").read_text(encoding="utf-8"),)
    return out


def _identified_params(ident, name):
    exp = IdentifiedArtifact.from_dict(ident)["fr"]
    assert exp.selected.model == name
    return exp.selected_fit.values


@pytest.mark.slow  # fixture designs: three identify+design runs, ~24 s CPU (issue 23)
@pytest.mark.parametrize("select", list(TRUTH))
def test_design_json_carries_the_selected_friction_model(designs, select):
    design, ident, _ = designs[select]
    friction = friction_from_dict(design["drive"]["friction"])
    assert friction.kind == select
    lin = FrictionLinearisation.from_dict(design["friction_linearisation"])
    assert lin.model == select and lin.omega_op == OMEGA_OP
    assert "Fig. 5.12" in lin.reason
    params = _identified_params(ident, select)
    assert {k: design["drive"]["friction"][k] for k in params} == params
    # every friction parameter is sourced from the friction experiment
    src = design["parameter_sources"]
    assert {k: src[k] for k in params} == dict.fromkeys(params, "identified:fr")


@pytest.mark.slow  # fixture designs: three identify+design runs, ~24 s CPU (issue 23)
@pytest.mark.parametrize("select", list(TRUTH))
def test_the_linearisation_is_the_tangent_of_the_model_used(designs, select):
    design, _, _ = designs[select]
    friction = friction_from_dict(design["drive"]["friction"])
    lin = FrictionLinearisation.from_dict(design["friction_linearisation"])
    for line in lin.lines():
        w, h = line.omega, 1e-4 * abs(line.omega)
        numeric = (friction.torque(w + h) - friction.torque(w - h)) / (2 * h)
        assert line.slope == pytest.approx(float(numeric), rel=1e-6)
        assert line.torque == pytest.approx(float(friction.torque(w)), rel=1e-12)
        assert line.offset + line.slope * w == pytest.approx(line.torque, rel=1e-12)


@pytest.mark.slow  # fixture designs: three identify+design runs, ~24 s CPU (issue 23)
def test_the_selection_changes_the_design_model(designs):
    drives = {s: designs[s][0]["drive"] for s in TRUTH}
    kinds = {s: d["friction"]["type"] for s, d in drives.items()}
    assert len(set(kinds.values())) == 3, kinds
    # the rest of the model is the same project (thesis defaults): only the friction differs
    for s in ("stribeck", "coulomb_viscous_asym"):
        rest = {k: v for k, v in drives[s].items() if k != "friction"}
        assert rest == {k: v for k, v in drives["coulomb_viscous"].items() if k != "friction"}
        assert designs[s][0]["check_inputs"] != designs["coulomb_viscous"][0]["check_inputs"]


@pytest.mark.slow  # fixture designs: three identify+design runs, ~24 s CPU (issue 23)
def test_asymmetric_linearisation_is_per_direction(designs):
    design, ident, _ = designs["coulomb_viscous_asym"]
    lin = FrictionLinearisation.from_dict(design["friction_linearisation"])
    p = _identified_params(ident, "coulomb_viscous_asym")
    assert lin.negative is not None
    # offsets are the two Coulomb levels (eq. 5.9 per direction)
    assert lin.positive.offset == pytest.approx(p["F_vs_pos"], rel=1e-9)
    assert lin.negative.offset == pytest.approx(-p["F_vs_neg"], rel=1e-9)
    assert p["F_vs_pos"] == pytest.approx(4.4e-3, rel=0.02)    # the truth, identified
    assert p["F_vs_neg"] == pytest.approx(2.6e-3, rel=0.02)


@pytest.mark.slow  # fixture designs: three identify+design runs, ~24 s CPU (issue 23)
def test_asymmetric_slopes_are_the_identified_per_direction_viscous_terms(designs):
    design, ident, _ = designs["coulomb_viscous_asym"]
    lin = FrictionLinearisation.from_dict(design["friction_linearisation"])
    p = _identified_params(ident, "coulomb_viscous_asym")
    assert lin.positive.slope == pytest.approx(p["F_vd_pos"], rel=1e-9)
    assert lin.negative.slope == pytest.approx(p["F_vd_neg"], rel=1e-9)


@pytest.mark.slow  # fixture designs: three identify+design runs, ~24 s CPU (issue 23)
@pytest.mark.parametrize("select", list(TRUTH))
def test_the_report_shows_the_friction_the_design_used(designs, select):
    """The design section's linearisation table names the selected model and has the tangent
    at +ω_op and -ω_op (an odd model says its negative line mirrors the positive one)."""
    design, _, html = designs[select]
    lin = FrictionLinearisation.from_dict(design["friction_linearisation"])
    caption = html.index(f"Friction used by the design: {select} (")
    assert "linearised at ω_op = ±30 rad/s" in html[caption:caption + 2000]
    table = html[caption:html.index("</table>", caption)]
    assert "slope dτ/dω [N·m·s/rad]" in table and "offset [N·m]" in table
    for line in lin.lines():
        assert f"<td>{line.omega:+g}</td><td class=\"num\">{fmt(line.torque)}</td>" in table
    assert ("odd model" in table) == (lin.negative is None)
    assert (lin.negative is not None) == (select == "coulomb_viscous_asym")


def test_stribeck_slope_is_analytic():
    """dτ/dω of the Gaussian Stribeck curve: F_vd − 2|ω|(F_s − F_vs)/ω_s² e^{−(ω/ω_s)²}."""
    f = StribeckFriction(F_vd=1e-4, F_vs=3e-3, F_s=6e-3, omega_s=2.0)
    for w in (0.3, 1.0, 2.0, -1.5, 7.0):
        expected = 1e-4 - 2 * abs(w) * 3e-3 / 4.0 * math.exp(-(w / 2.0) ** 2)
        assert f.slope(w) == pytest.approx(expected, rel=1e-12)
    assert ViscousFriction(F_vl=3.47e-4).slope(5.0) == 3.47e-4
    with pytest.raises(ProjectError, match="no slope at omega = 0"):
        f.slope(0.0)


def test_coulomb_viscous_linearisation_is_eq_5_9_itself():
    """For eq. (5.9) the tangent is the model: slope F_vd, offset F_vs, odd (no negative)."""
    lin = linearise(CoulombViscousFriction(F_vd=1.49e-4, F_vs=4.3e-3), omega_op=30.0,
                    reason="test")
    assert lin.negative is None and lin.model == "coulomb_viscous"
    assert lin.positive.slope == 1.49e-4
    assert lin.positive.offset == pytest.approx(4.3e-3, rel=1e-12)
    assert FrictionLinearisation.from_dict(lin.to_dict()) == lin


@pytest.mark.parametrize("select", ["coulomb_viscous", "stribeck"])
def test_the_gray_box_refines_eq_5_9_only(tmp_path, select):
    """A later gray-box fit's F_vd, F_vs (eq. (5.9)) refine a selected coulomb_viscous model;
    a selected Stribeck model keeps its own F_vd, F_vs, fitted together with its F_s, ω_s (the
    mix gave a breakaway level below the Coulomb level on the default project's data)."""
    from jointlab.design_model import drive_model_for_design
    from jointlab.project import load_project
    from sysid.fit_records import GrayboxStart
    from sysid.identified import FrictionExperiment, GrayboxExperiment, Selection
    from sysid.plateaus import PlateauTable
    from sysid.results import FitResult, Param

    f = tmp_path / "p.toml"
    f.write_text('name = "x"\n[experiments.fr]\nkind = "friction_steps"\nformat = "plateaus"\n'
                 'file = "m.csv"\n[experiments.gb]\nkind = "graybox"\nfile = "g.csv"\n',
                 encoding="utf-8")
    own = {"coulomb_viscous": {"F_vd": 1.2e-4, "F_vs": 4.0e-3},
           "stribeck": {"F_vd": 1.2e-4, "F_vs": 4.0e-3, "F_s": 6.0e-3, "omega_s": 2.0}}[select]

    def fit(model, values):
        return FitResult(model, tuple(Param(k, v, "") for k, v in values.items()), cost=0.0,
                         n_samples=4)

    plateaus = PlateauTable(t_start=(None,) * 2, t_end=(None,) * 2, omega=(-1.0, 1.0),
                            tau=(-4e-3, 4e-3), omega_se=(None,) * 2, tau_se=(None,) * 2,
                            n_samples=(1, 1))
    gray = {"J_m": 18e-6, "F_vd": 1.5e-4, "F_vs": 4.3e-3}
    ident = IdentifiedArtifact({
        "fr": FrictionExperiment(models={select: fit(select, own)},
                                 selected=Selection(select, "t"), plateaus=plateaus),
        "gb": GrayboxExperiment(models={"two_mass": fit("two_mass", gray)},
                                selected=Selection("two_mass", "t"),
                                start=GrayboxStart(values={}, friction_from="fr", ecm_from="x"),
                                sample_time_s=1e-3)})
    model, sources = drive_model_for_design(load_project(f), ident)
    assert model.friction.kind == select and model.J_m == gray["J_m"]
    if select == "coulomb_viscous":
        assert (model.friction.F_vd, model.friction.F_vs) == (gray["F_vd"], gray["F_vs"])
        assert sources["F_vd"] == sources["F_vs"] == "identified:gb"
    else:
        assert {k: getattr(model.friction, k) for k in own} == own
        assert {k: sources[k] for k in own} == dict.fromkeys(own, "identified:fr")
