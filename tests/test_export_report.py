"""issue 24: the report's "Firmware" section when an export exists (export.json beside the
other artifacts): digest, numeric type, the check it was made under, the scaling table and the
C step against the Python step; absent, the section says how to make one. export.json round
trips through its record."""

from __future__ import annotations

import json
import shutil

import pytest
from export_helpers import build, write_project

from design.firmware_c import closedloop
from design.firmware_c.artifact import ExportArtifact
from design.firmware_c.scaling import scaling_for
from design.firmware_c.spec import digest
from jointlab import pipeline
from jointlab.design_model import drive_model_for_design
from jointlab.design_steps import loop_specs
from jointlab.export_steps import firmware_spec
from jointlab.report_steps import read_artifacts
from reports.html import render_report

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rep")
    project = pipeline.load(write_project(folder))
    spec, note = firmware_spec(project, None, numeric="q31")
    model, _ = drive_model_for_design(project, None)
    scaling = scaling_for(spec, model)
    lib, _ = build(spec, folder / "c", scaling=scaling)
    sspec, tspec, _ = loop_specs(project)
    sil = closedloop.comparisons(lib, spec, scaling, model, speed_spec=sspec,
                                 torque_spec=tspec, workdir=folder / "cm")
    art = ExportArtifact(project=project.name, digest=digest(spec), numeric="q31",
                         checks_passed=True, checks_verdict="PASS: all 23 specs passed",
                         spec=spec, scaling=scaling, files={"jointlab_ctrl.h": "sha256:0"},
                         gains_note=note, sil=sil)
    out = folder / "out"
    out.mkdir()
    (out / "export.json").write_text(json.dumps(art.to_dict()), encoding="utf-8")
    return art, out


@pytest.mark.slow  # export + compile + report, ~3 s CPU (issue 23)
def test_export_json_round_trips(export):
    art, out = export
    assert ExportArtifact.from_dict(json.loads((out / "export.json").read_text())) == art
    assert all(c.passed for c in art.sil), [c.name for c in art.sil if not c.passed]


def test_firmware_section_is_drawn_from_export_json(export):
    art, out = export
    artifacts = read_artifacts(out)        # what `jointlab report` reads from OUT
    assert set(artifacts) == {"export"}
    html = render_report(artifacts, command="jointlab report p.toml", rendered_at="x",
                         workers=1)
    sec = html[html.index('id="firmware"'):]
    for text in (art.digest, "q31", "Fixed-point scaling (q31)", "JL_SPEED_K",
                 "speed step, C in the check", "position step, C cascade in the check",
                 "position step, closed around the twin", "omega_hat", "theta_l"):
        assert text in sec, text
    assert sec.count("<svg") >= 4 and "could not be drawn" not in html


def test_without_an_export_the_section_says_how(export):
    html = render_report({}, command="jointlab report p.toml", rendered_at="x", workers=1)
    assert "Not exported: `jointlab export PROJECT --out OUT`" in html
    # an export is a command of its own: its absence is not listed as missing at the top
    import re

    banner = re.search(r"Not in this report \(artifact absent\): ([^<]*)</p>", html)
    assert banner and "Firmware" not in banner.group(1)
