"""`jointlab run` does what the data supports (jointlab/stages.py): the three bundled real
projects run end to end, skipped stages are listed with their reasons, and `check` names the
drive model it checked."""

from __future__ import annotations

import json

import pytest

from conftest import REAL, REPO
from jointlab.cli import main
from jointlab.project import load_project
from jointlab.stages import plan

DEFAULT = REPO / "datasets" / "thesis_drive" / "project.toml"


def _run(name, tmp_path, capsys):
    out = tmp_path / name
    rc = main(["run", str(REAL / name / "project.toml"), "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert not [ln for ln in cap.err.splitlines() if ln.startswith("error:")]
    html = (out / "report.html").read_text(encoding="utf-8")
    stages = json.loads((out / "stages.json").read_text())
    return out, html, stages, cap


@pytest.mark.slow  # identify + design runs, ~3 s CPU (issue 23)
def test_emps_run_designs_rigid_loops(tmp_path, capsys):
    """EMPS (rigid linear axis): identify → rigid design → check → report; muscle skipped."""
    out, html, stages, _ = _run("emps", tmp_path, capsys)
    assert stages["design_kind"] == "rigid" and stages["skipped"] == ["muscle"]
    design = json.loads((out / "design.json").read_text())
    assert design["drive"]["inertia"] == pytest.approx(95.1089, rel=1e-3)
    assert design["drive"]["viscous"] == pytest.approx(203.5034, rel=1e-3)
    assert design["parameter_sources"]["inertia"] == "identified:idim"
    assert design["spec"]["sample_time_s"] == pytest.approx(1e-3, rel=1e-3)
    for loop in ("rigid_speed", "rigid_position"):
        vd = design[loop]["verdict"]["discrete"]
        assert vd["stable"] and vd["phase_margin_deg"] >= 60.0
    checks = json.loads((out / "checks.json").read_text())
    assert checks["passed"] and {r["loop"] for r in checks["checks"]} == {
        "rigid_speed", "rigid_position"}
    assert "identified from" in checks["drive_model"]
    assert 'id="stage-table"' in html and "rigid_speed loop" in html


@pytest.mark.parametrize("name,what", [("rvim_friction", "friction only"),
                                       ("sea_spring", "spring stiffness only")])
def test_identification_only_projects_run_to_a_report(name, what, tmp_path, capsys):
    out, html, stages, cap = _run(name, tmp_path, capsys)
    assert stages["skipped"] == ["design", "check", "muscle"]
    reasons = {s["name"]: s["reason"] for s in stages["stages"]}
    assert what in reasons["design"] and 'kind = "idim"' in reasons["design"]
    assert f"design skipped: a rigid drive with {what}" in cap.err
    assert not (out / "design.json").exists() and not (out / "checks.json").exists()
    # the report lists each skipped stage with its reason (autoescaped)
    for stage in ("design", "check", "muscle"):
        assert f"<li>{stage}: " in html
        # the section of a skipped stage says so instead of asking for the artifact
        assert f"{stage} skipped by jointlab run: " in html
    assert "What was identified" in html


def test_skipped_stage_removes_stale_artifacts(tmp_path, capsys):
    out = tmp_path / "rvim_friction"
    out.mkdir()
    (out / "design.json").write_text("{}")
    _run("rvim_friction", tmp_path, capsys)
    assert not (out / "design.json").exists()


def test_default_project_plan_runs_every_stage():
    p = plan(load_project(DEFAULT))
    assert p.skipped == () and p.design_kind == "cascade"


def test_two_mass_project_without_graybox_says_catalogue_stands_in(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('name = "x"\n[drive]\nmodel = "two_mass"\n', encoding="utf-8")
    p = plan(load_project(f))
    assert p.skipped[0].name == "identify" and p.runs("design")
    assert "thesis catalogue values stand in" in p["design"].reason


@pytest.mark.slow  # identify + design runs, ~3 s CPU (issue 23)
def test_rigid_project_with_inertia_param_designs(tmp_path, capsys):
    """Inertia from [drive.params] and no experiment: the rigid loops at the stated 2 ms."""
    f = tmp_path / "p.toml"
    f.write_text('name = "axis"\n[drive]\nmodel = "rigid"\n[drive.params]\ninertia = 2e-4\n'
                 'F_vd = 1e-3\n[design.speed]\nsample_time_s = 0.002\n', encoding="utf-8")
    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out)]) == 0
    d = json.loads((out / "design.json").read_text())
    assert d["spec"]["sample_time_s"] == 0.002 and d["parameter_sources"]["inertia"] == "project"
    assert "identify skipped" in capsys.readouterr().err


def test_design_verb_without_inertia_exits_2_with_the_reason(tmp_path, capsys):
    assert main(["design", str(REAL / "sea_spring" / "project.toml"), "--out",
                 str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out" / "design.json").exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: design: a rigid drive with spring")


def test_check_names_the_model_and_uses_an_earlier_identification(tmp_path, capsys,
                                                                   monkeypatch):
    """Without --identified: catalogue values, said so; after `identify` into out/<name>/ (the
    default folder), `check` uses that identified.json and names it."""
    monkeypatch.chdir(tmp_path)
    emps = REAL / "emps" / "project.toml"
    # rigid axis: nothing identified yet, no inertia given -> bad input, with the fix
    assert main(["check", str(emps)]) == 2
    assert "identify" in capsys.readouterr().err
    assert main(["identify", str(emps)]) == 0
    capsys.readouterr()
    assert main(["check", str(emps)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("drive model checked: identified from out/emps/identified.json")


def test_check_without_identification_says_catalogue(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "p.toml"
    f.write_text('name = "x"\n[drive]\ngear_ratio = 100\n', encoding="utf-8")
    main(["check", str(f)])
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("drive model checked: not identified")
    assert "thesis catalogue values for J_m" in line


def test_asymmetric_friction_reaches_the_cascade_model(tmp_path):
    """A selected coulomb_viscous_asym model (F_vd_pos/neg, F_vs_pos/neg) is the cascade's
    friction model itself, its Coulomb levels per direction (it was silently dropped, then
    averaged); every parameter is sourced from the experiment."""
    from jointlab.design_model import drive_model_for_design

    f = tmp_path / "p.toml"
    from sysid.identified import FrictionExperiment, IdentifiedArtifact, Selection
    from sysid.plateaus import PlateauTable
    from sysid.results import FitResult, Param

    f.write_text('name = "x"\n[experiments.fr]\nkind = "friction_steps"\nformat = "plateaus"\n'
                 'file = "m.csv"\n', encoding="utf-8")

    values = {"F_vd_pos": 1e-4, "F_vd_neg": 3e-4, "F_vs_pos": 2e-3, "F_vs_neg": 4e-3}
    fit = FitResult("coulomb_viscous_asym", tuple(Param(n, v, "") for n, v in values.items()),
                    cost=0.0, n_samples=4)
    plateaus = PlateauTable(t_start=(None,) * 2, t_end=(None,) * 2, omega=(-1.0, 1.0),
                            tau=(-4.3e-3, 2.1e-3), omega_se=(None,) * 2, tau_se=(None,) * 2,
                            n_samples=(1, 1))
    ident = IdentifiedArtifact({"fr": FrictionExperiment(
        models={"coulomb_viscous_asym": fit}, selected=Selection("coulomb_viscous_asym", "t"),
        plateaus=plateaus)})
    model, sources = drive_model_for_design(load_project(f), ident)
    assert model.friction.stick_band() == pytest.approx((-4e-3, 2e-3))
    assert model.friction.torque(10.0) > 2e-3 and model.friction.torque(-10.0) < -4e-3
    assert {k: sources[k] for k in values} == dict.fromkeys(values, "identified:fr")
