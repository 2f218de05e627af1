"""The gate checks exactly what it says (issue 12): a wrong ``--identified`` is an error naming
the key, never replaced by the thesis values; every artifact states where the gains and the
parameters came from; a physically impossible fit fails the check and heads the report."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from test_hostile_inputs import project, rejected

from jointlab.cli import main

GAINS = "[design.speed]\ngains = { k = 0.00312, i = 0.312 }\n"


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    """A real identified.json of the small friction project (and its folder)."""
    root = tmp_path_factory.mktemp("ident")
    proj = project(root)
    assert main(["identify", str(proj), "--out", str(root / "out")]) == 0
    return root, json.loads((root / "out" / "identified.json").read_text())


def _experiments(change):
    """A mutation of identified.json's ``experiments`` object (the rest kept)."""
    return lambda d: {**d, "experiments": change(d["experiments"])}


@pytest.mark.parametrize("mutate,needle", [
    (lambda d: [1, 2], "JSON list"),
    (lambda d: {k: v for k, v in d.items() if k != "version"}, "format version None"),
    (lambda d: {**d, "version": 0}, "an older format"),
    (lambda d: {**d, "version": 99}, "a newer format"),
    (lambda d: {**d, "artifact": "design"}, "not a jointlab identified.json"),
    (_experiments(lambda e: {"nonexistent": 1, **e}), "'nonexistent'"),
    (_experiments(lambda e: {}), "'friction' is missing"),
    (_experiments(lambda e: {"friction": {"kind": "friction_steps", "models": 5}}),
     "friction.selected"),
    (_experiments(lambda e: {"friction": {**e["friction"], "models": 5}}), "friction.models"),
    (_experiments(lambda e: {"friction": {**e["friction"], "kind": "graybox"}}),
     "friction.kind"),
    (_experiments(lambda e: {"friction": {**e["friction"], "selected": {"model": "magic"}}}),
     "friction.selected.model"),
    (lambda d: _set_value(d, "coulomb_viscous", "F_vs", "0.1"), "F_vs.value"),
    (lambda d: _set_value(d, "coulomb_viscous", "F_vs", -0.5), "violates F_vs >= 0"),
])
def test_malformed_or_mismatching_identified_is_exit_2(identified, tmp_path, capsys, mutate,
                                                       needle):
    root, data = identified
    proj = project(tmp_path, extra="")
    bad = tmp_path / "identified.json"
    bad.write_text(json.dumps(mutate(json.loads(json.dumps(data)))))
    rejected(tmp_path, capsys, ["check", str(proj), "--identified", str(bad)], needle)
    rejected(tmp_path, capsys, ["design", str(proj), "--identified", str(bad), "--out",
                                str(tmp_path / "out")], needle)


def _set_value(d, model, name, value):
    d["experiments"]["friction"]["selected"] = {"model": model, "reason": "test"}
    d["experiments"]["friction"]["models"][model]["params"][name]["value"] = value
    return d


@pytest.mark.slow  # identify + check runs, ~2 s CPU each (issue 23)
def test_identified_values_are_used_and_their_source_recorded(identified, tmp_path, capsys):
    root, data = identified
    proj = project(tmp_path, extra="")
    proj.write_text(proj.read_text() + GAINS)
    path = tmp_path / "identified.json"
    path.write_text(json.dumps(data))
    out = tmp_path / "out"
    assert main(["design", str(proj), "--identified", str(path), "--out", str(out)]) == 0
    design = json.loads((out / "design.json").read_text())
    sel = data["experiments"]["friction"]["selected"]["model"]
    assert design["identified_from"] == str(path)
    if sel == "coulomb_viscous":
        assert design["parameter_sources"]["F_vs"] == "identified:friction"
        assert design["drive"]["friction"]["F_vs"] == pytest.approx(
            data["experiments"]["friction"]["models"][sel]["params"]["F_vs"]["value"])
    assert design["parameter_sources"]["J_m"] == "thesis"
    assert design["gain_sources"]["speed"].startswith("firmware")
    capsys.readouterr()
    rc = main(["check", str(proj), "--identified", str(path), "--json", str(tmp_path / "c.json"),
               "--junit", str(tmp_path / "c.xml")])
    assert rc in (0, 1)
    checks = json.loads((tmp_path / "c.json").read_text())
    assert checks["identified_from"] == str(path)
    assert checks["parameter_sources"] == design["parameter_sources"]
    assert checks["gain_sources"]["position"].startswith("designed")
    # every testcase states its gain source, as a property and in its output
    suite = ET.parse(tmp_path / "c.xml").getroot()
    cases = suite.findall("testcase")
    assert cases and len(cases) == len(checks["checks"])
    for case in cases:
        prop = case.find("properties/property[@name='gain_source']")
        assert prop is not None and prop.get("value") in ("firmware", "designed")
        assert case.find("system-out").text.startswith("gains: " + prop.get("value"))
        loop = case.get("classname")
        assert prop.get("value") == ("firmware" if loop == "speed" else "designed")


def test_implausible_fit_fails_the_check_and_heads_the_report(identified, tmp_path, capsys):
    root, data = identified
    proj = project(tmp_path, extra="")
    proj.write_text(proj.read_text() + GAINS)
    data = json.loads(json.dumps(data))
    sel = data["experiments"]["friction"]["selected"]["model"]
    why = "the normal matrix JᵀJ has condition number 1e+20 (test)"
    data["experiments"]["friction"]["models"][sel]["plausible"] = False
    data["experiments"]["friction"]["models"][sel]["plausibility"] = [why]
    data["experiments"]["friction"]["plausible"] = False
    data["experiments"]["friction"]["plausibility"] = [why]
    path = tmp_path / "identified.json"
    path.write_text(json.dumps(data))
    rc = main(["check", str(proj), "--identified", str(path), "--junit", str(tmp_path / "c.xml")])
    assert rc == 1
    suite = ET.parse(tmp_path / "c.xml").getroot()
    failing = [c for c in suite.findall("testcase") if c.find("failure") is not None]
    assert any(c.get("name") == "friction.plausible" for c in failing)

    from reports.html import render_report

    html = render_report({"identified": data}, command="test", rendered_at="2026-01-01")
    banner = html.index("physically implausible identification")
    assert 'class="summary fail"' in html[banner - 200:banner]
    assert banner < html.find("Provenance") or html.find("Provenance") < 0


# ------------------------------------------------------------------------------------------
# plausibility of the fits themselves


def test_constant_torque_does_not_select_negative_coulomb_friction():
    """The issue's case: tau = +0.01 at every speed. The asymmetric model fits it exactly with
    F_vs_neg = -0.01 (friction pushing the motion): implausible, so never selected."""
    from sysid.data import Log
    from sysid.friction import FrictionFit

    t = np.arange(4000) * 1e-3
    w = np.repeat([-20.0, -10.0, -5.0, 5.0, 10.0, 20.0, 30.0, -30.0], 500)
    fit = FrictionFit().fit(Log.from_arrays(t=t, kind="friction_steps",
                                            signals={"omega_m": w,
                                                     "tau_m": np.full_like(t, 0.01)}))
    asym = fit.results_["coulomb_viscous_asym"]
    assert not asym.plausible
    assert any("F_vs_neg" in f for f in asym.plausibility)
    assert fit.results_[fit.selected_].plausible
    assert asym.to_dict()["plausible"] is False


def test_plausibility_rules_and_conditioning():
    from sysid.results import CONDITION_LIMIT, Param, normal_matrix_condition, plausibility

    ok = (Param("J_m", 1e-5, "kg*m^2"), Param("F_vs", 0.0, "N*m"))
    assert plausibility(ok, rules={"J_m": ">0", "F_vs": ">=0"}) == ()
    bad = (Param("J_m", -1e-5, "kg*m^2"), Param("F_vs", -0.1, "N*m"))
    found = plausibility(bad, rules={"J_m": ">0", "F_vs": ">=0"})
    assert len(found) == 2 and "J_m" in found[0] and "wrong sign" in found[1]
    rng = np.random.default_rng(3)
    x = rng.normal(size=200)
    # different units are not ill-conditioning (columns are scaled) ...
    assert normal_matrix_condition(np.column_stack([x, 1e-9 * rng.normal(size=200)])) < 100
    # ... a column that repeats another to 1e-10 is: κ(JᵀJ) ~ 1e20 > 1/eps
    jac = np.column_stack([x, x * (1 + 1e-10 * rng.normal(size=200))])
    assert normal_matrix_condition(jac) > CONDITION_LIMIT
    assert plausibility(ok, rules={}, jac=jac)
