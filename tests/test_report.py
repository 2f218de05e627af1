"""The HTML design report (reports/, jointlab/report_steps.py).

The fixture artifacts are built the way the pipeline builds them where the producers exist:
friction by :class:`sysid.friction.FrictionFit` on synthetic plateaus; the ECM loops and the
gray-box validation records are small analytic records of :mod:`sysid.identified`; design.json
and checks.json are those of the real default run (tests/data/report_artifacts.json, written by
jointlab.design_steps as design.drive.artifacts objects), with a user string injected into the
project name and one check.
"""

from __future__ import annotations

import copy
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import control
import numpy as np
import pytest

from reports.figures import NoData, render_svg
from reports.figures import control as cfig
from reports.figures import identification as ifig
from reports.html import render_report

EVIL = "<script>alert(1)</script>"

REAL = Path(__file__).with_name("data") / "report_artifacts.json"
# Table 5.7's viscous friction of the motor (the synthetic friction plateaus)
F_VD = 1.49e-4


def make_artifacts(rng) -> dict:
    """A full artifact set (all five JSON files) with an evil experiment and column name;
    ``identified`` is the :class:`~sysid.identified.IdentifiedArtifact` the report step reads."""
    from sysid.fit_records import (
        ECMDiscretisationCheck,
        FrequencyResponseBand,
        GrayboxStart,
        HysteresisLoop,
        SignalPair,
        ValidationRun,
    )
    from sysid.friction import FrictionFit
    from sysid.identified import (
        ElastomerExperiment,
        GrayboxExperiment,
        IdentifiedArtifact,
        Selection,
    )
    from sysid.plateaus import PlateauTable
    from sysid.results import FitResult, Param

    # ---- friction: synthetic plateaus around the Table 5.7 Coulomb/viscous values ---------
    w = np.array([-30, -25, -20, -15, -10, -7, -5, -3, 3, 5, 7, 10, 15, 20, 25, 30], float)
    tau = F_VD * w + 4.3e-3 * np.sign(w) + rng.normal(0, 1e-4, w.size)
    table = PlateauTable(t_start=(None,) * w.size, t_end=(None,) * w.size, omega=tuple(w),
                         tau=tuple(tau), omega_se=(0.01,) * w.size, tau_se=(1e-4,) * w.size,
                         n_samples=(500,) * w.size, source="friction_steps.csv")
    friction = FrictionFit().fit(table).to_result()
    # ---- ECM (eq. (5.1)-like spring-damper) loops and frequency response ------------------
    t = np.linspace(0, 2 * np.pi, 200)
    k1, d1 = 4.0, 0.02
    loops = []
    for label, f in (("low frequency", 1.0), ("high frequency", 10.0)):
        th = 0.05 * np.sin(t)
        thd = 0.05 * f * np.cos(t)
        loops.append(HysteresisLoop(
            file=label, t=tuple(t.tolist()), theta_s=tuple(th.tolist()),
            tau_measured=tuple((k1 * th + d1 * thd + rng.normal(0, 0.004, t.size)).tolist()),
            tau_model=tuple((k1 * th + d1 * thd).tolist())))
    om = np.logspace(-1, 3, 60)
    mag = np.abs(k1 + 1j * d1 * om)
    se_k1, se_d1, rho = 0.05, 0.015, 0.97
    ecm_fit = FitResult(
        "ecm", (Param("k1", k1, "N*m/rad", stderr=se_k1, lower=0, upper=1e3),
                Param("d1", d1, "N*m*s/rad", stderr=se_d1, lower=0, upper=10)),
        cost=1.0, n_samples=400,
        covariance=((se_k1 ** 2, rho * se_k1 * se_d1), (rho * se_k1 * se_d1, se_d1 ** 2)),
        fit_percent={"tau_l": 93.2}, residual_rms={"tau_l": 0.004},
        diagnostics=("k1 and d1: correlation +0.970 — only a combination of them is "
                     "determined",))
    ecm = ElastomerExperiment(
        models={"ecm": ecm_fit}, selected=Selection("ecm", "only model"),
        band_rad_s=(1.0, 100.0), loops=tuple(loops),
        frequency_response=FrequencyResponseBand(
            omega_rad_s=tuple(om.tolist()), magnitude=tuple(mag.tolist()),
            phase_deg=tuple(np.degrees(np.angle(k1 + 1j * d1 * om)).tolist()), n_sigma=2.0,
            magnitude_lower=tuple((mag * 0.9).tolist()),
            magnitude_upper=tuple((mag * 1.1).tolist())),
        discrete=ECMDiscretisationCheck(
            num=(1.0, 0.0, 0.0), den=(1.0, 0.0, 0.0), dt=4e-3, method="tustin",
            band_rad_s=(1.0, 100.0), max_relative_error=1e-4, omega_check_rad_s=78.5,
            max_relative_error_to_omega=1e-3, estimator_coefficient_difference=0.0))
    # ---- gray-box validation records (Fig. 5.7) ------------------------------------------
    tv = np.linspace(0, 2, 300)
    val = []
    for i in (1, 2):
        th = np.sin(2 * np.pi * i * tv)
        fp = {"theta_m": 95.0 + i, "omega_m": 90.0 + i}
        val.append(ValidationRun(
            file=f"validation_{i}.csv", fit_percent=fp,
            fit_percent_mean=sum(fp.values()) / len(fp), t=tuple(tv.tolist()), signals={
                "theta_m": SignalPair(
                    measured=tuple((th + rng.normal(0, 0.02, tv.size)).tolist()),
                    simulated=tuple(th.tolist())),
                "omega_m": SignalPair(
                    measured=tuple(np.gradient(th, tv).tolist()),
                    simulated=tuple((0.97 * np.gradient(th, tv)).tolist()))}))
    two_mass = FitResult("two_mass", (Param("J_m", 18.64e-6, "kg*m^2", stderr=2e-7,
                                            lower=12e-6, upper=19e-6, at_bound=True),),
                         cost=1.0, n_samples=300, fit_percent={"theta_m": 97.0})
    graybox = GrayboxExperiment(
        models={"two_mass": two_mass}, selected=Selection("two_mass", "configured"),
        start=GrayboxStart(values={"J_m": 18e-6}, friction_from="Table 5.6",
                           ecm_from="Table 5.2"),
        sample_time_s=1e-3, validation=tuple(val))
    identified = IdentifiedArtifact(experiments={"friction": friction, EVIL: ecm,
                                                 "graybox": graybox})
    # ---- design and checks: the real default run's, a user string in a check and the name ---
    real = json.loads(REAL.read_text(encoding="utf-8"))
    design = real["design"]
    checks = list(real["checks"]["checks"])
    checks.append({"loop": "position", "name": f"k_p range {EVIL}", "required": [0.001, 200],
                   "achieved": 250.0, "pass": False, "unit": "N*m/rad", "kind": "range",
                   "source": "firmware", "note": ""})
    n_failed = sum(1 for c in checks if not c["pass"])
    # ---- muscles: the typed muscle.json of a real run (trimmed), design.bio.artifact -------
    muscle = json.loads((Path(__file__).with_name("data") / "report_artifacts.json").read_text(
        encoding="utf-8"))["muscle"]
    provenance = {
        "artifact": "provenance", "version": 1,
        "project": "/data/thesis-drive/project.toml",
        "project_text": f'name = "thesis-drive"\n# {EVIL}\n[drive]\ngear_ratio = 100\n',
        "logs": [{"experiment": "friction", "role": "estimation", "file": "friction_steps.csv",
                  "sha256": "ab" * 32, "kind": "friction_steps", "n_samples": 40000,
                  "sample_time_s": 0.001, "duration_s": 40.0,
                  "columns": {"omega_m": "speed_rpm", "tau_m": EVIL},
                  "units": {"omega_m": "rpm"}, "warnings": ["resampled to 1 ms grid"]},
                 {"experiment": EVIL, "role": "validation", "file": f"{EVIL}.csv",
                  "sha256": "cd" * 32, "kind": "elastomer", "n_samples": 400,
                  "sample_time_s": 0.01, "duration_s": 4.0, "columns": {}, "units": {},
                  "warnings": []}],
        "versions": {"jointlab": "0.1.0", "numpy": np.__version__},
        "date": "2026-01-02T03:04:05+00:00",
    }
    return {"provenance": provenance, "identified": identified, "design": design,
            "checks": dict(real["checks"], project=f"thesis-drive {EVIL}", passed=n_failed == 0,
                           n_failed=n_failed, checks=checks),
            "muscle": muscle}


@pytest.fixture(scope="module")
def artifacts():
    return make_artifacts(np.random.default_rng(20261213))


@pytest.fixture(scope="module")
def html(artifacts):
    return render_report(artifacts, command="jointlab report project.toml --out out",
                         rendered_at="2026-01-02T03:04:05+00:00")


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[str] = []
        self.text: list[str] = []
        self.ids: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.ids += [v for k, v in attrs if k == "id"]

    def handle_data(self, data):
        self.text.append(data)


def _parse(html: str) -> _Collect:
    p = _Collect()
    p.feed(html)
    return p


# ---- the page as a whole -------------------------------------------------------------------


def test_report_is_self_contained_and_prints_well(html):
    """One file, no network: no external URLs, scripts, links or imports; print stylesheet."""
    assert not re.search(r'(src|href)\s*=\s*"(https?:)?//', html)
    assert "<script" not in html.lower() and "<link" not in html.lower()
    assert "@import" not in html and "url(http" not in html
    assert "@media print" in html and "break-before: page" in html
    assert "break-inside: avoid" in html
    assert len(html.encode()) < 3_000_000  # "under a few MB"


def test_verdict_table_is_on_top_with_counts_and_text_labels(html, artifacts):
    checks = artifacts["checks"]["checks"]
    n_pass = sum(c["pass"] for c in checks)
    assert html.index('id="verdict-table"') < html.index('id="provenance"')
    assert f"{n_pass} of {len(checks)} checks passed, {len(checks) - n_pass} FAILED" in html
    table = html[html.index('id="verdict-table"'):html.index("</table>",
                                                             html.index('id="verdict-table"'))]
    # colour AND a text label for every row
    assert table.count('class="pass">PASS<') == n_pass
    assert table.count('class="fail">FAIL<') == len(checks) - n_pass
    # required and achieved with units: the speed phase margin spec (>= 45 deg)
    pm = next(c for c in checks if c["loop"] == "speed"
              and c["name"] == "phase_margin (continuous)")
    assert "≥ 45 deg" in table and f"{pm['achieved']:.4g} deg" in table


def test_user_strings_appear_as_text_never_as_markup(html):
    """Experiment, column, file and project names containing <script> are escaped."""
    assert EVIL not in html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    parsed = _parse(html)
    assert "script" not in parsed.tags
    text = "".join(parsed.text)
    assert f"{EVIL} — elastomer coupling model" in text       # experiment heading
    assert f"{EVIL}.csv" in text                              # file name
    assert f"thesis-drive {EVIL}" in text                     # project name (title, h1)


def test_element_ids_are_unique_across_inline_svgs(html):
    ids = _parse(html).ids
    assert len(ids) == len(set(ids))
    # every url(#id) / href="#id" inside the SVGs points at an existing id
    refs = set(re.findall(r'url\(#([^)]+)\)', html)) | set(re.findall(r'href="#([^"]+)"', html))
    assert refs <= set(ids)


def test_thesis_figure_numbers_label_the_reproduced_figures(html):
    for label in ("Fig. 5.6(b)", "Fig. 5.3(a)", "Fig. 5.3(b)", "Fig. 5.7(a)", "Fig. 5.7(b)",
                  "Fig. 5.11", "Fig. 5.12(b)", "Fig. 5.13 (left)", "Fig. 5.13 (right)",
                  "Fig. 5.14(a)", "Fig. 5.14(b)", "Fig. 2.7", "Fig. 2.14", "Fig. 3.11"):
        assert f'<span class="fignum">{label}</span>' in html, label
    assert 'class="missing"' not in html  # every fixture piece was drawable


@pytest.mark.slow  # renders the whole report again, 15-30 s CPU (issue 23)
def test_rendering_is_deterministic(artifacts, html):
    again = render_report(copy.deepcopy(artifacts), command="jointlab report project.toml "
                          "--out out", rendered_at="2026-01-02T03:04:05+00:00")
    assert again == html


@pytest.mark.slow  # renders the whole report again, 15-30 s CPU (issue 23)
def test_parallel_figure_rendering_gives_the_same_page(artifacts, html):
    """Figures drawn in forked worker processes (reports.sections.Builder.render) give the same
    HTML byte for byte as drawn in this process, and problems keep their order."""
    args = dict(command="jointlab report project.toml --out out",
                rendered_at="2026-01-02T03:04:05+00:00")
    one = render_report(copy.deepcopy(artifacts), workers=1, **args)
    two = render_report(copy.deepcopy(artifacts), workers=2, **args)
    assert one == two == html


@pytest.mark.slow  # draws every part's figures ahead once more: ~6 s CPU (issue 23's fast set)
def test_figures_drawn_ahead_give_the_same_page(artifacts, html):
    """jointlab run draws each part's figures in the worker that made its artifact (the drive
    sections', the muscle chapter's, the bio-inspired chapter's); the page made with them is
    the page drawn at once, byte for byte, though the muscle parts were drawn without knowing
    their number on the page, and the report then draws none itself."""
    from design.bio.artifact import MuscleArtifact
    from jointlab.report_steps import draw_analysis_ahead
    from reports import sections
    from reports.html import draw_part_figures

    art = MuscleArtifact.from_dict(copy.deepcopy(artifacts["muscle"]))
    parts = {"drive": draw_part_figures("drive", copy.deepcopy(artifacts)),
             "muscle": draw_analysis_ahead("muscle", art.muscle).figures,
             "bio": draw_analysis_ahead("bio", art.bio).figures}
    drawn = {k: v for figures in parts.values() for k, v in figures.items()}
    asked = []
    real = sections._draw_all
    sections._draw_all = lambda jobs, workers: asked.extend(jobs) or real(jobs, workers)
    try:
        page = render_report(copy.deepcopy(artifacts), drawn=drawn,
                             command="jointlab report project.toml --out out",
                             rendered_at="2026-01-02T03:04:05+00:00", workers=1)
    finally:
        sections._draw_all = real
    assert page == html
    assert asked == []  # every figure of the page was one drawn ahead
    assert all(parts.values())
    assert all(key.startswith(f"{part}.") for part, figures in parts.items() for key in figures)
    n_figures = html.count("<svg") + html.count("not available (")
    assert len(drawn) == n_figures
    assert all(kind in ("svg", "nodata") for _sig, (kind, _text) in drawn.values())
    assert "ahead-" not in page


@pytest.mark.slow  # draws the drive figures ahead: ~6 s CPU
def test_figures_drawn_ahead_are_taken_only_when_they_are_the_same_figure(artifacts):
    """A figure drawn ahead is used only with the same key, caption, drawer and size; a
    mismatched one is drawn again (never a figure in another figure's place)."""
    from reports.html import draw_part_figures

    drawn = draw_part_figures("drive", copy.deepcopy(artifacts))
    first, second = list(drawn)[:2]
    sig1, _ = drawn[first]
    sig2, _ = drawn[second]
    drawn[first] = (sig1, ("svg", "<svg>drawn-ahead-marker-1</svg>"))
    drawn[second] = (sig2[:-1] + (not sig2[-1],), ("svg", "<svg>drawn-ahead-marker-2</svg>"))
    page = render_report(copy.deepcopy(artifacts), drawn=drawn, command="c", rendered_at="x",
                         workers=1)
    assert "drawn-ahead-marker-1" in page
    assert "drawn-ahead-marker-2" not in page


@pytest.mark.slow  # renders the report three times: ~30 s CPU
def test_render_step_takes_figures_drawn_ahead_only_from_unchanged_content(tmp_path, artifacts):
    """report_steps keys the figures drawn ahead on the content of the artifacts they come
    from (the drive's files, one half of muscle.json): laid out anew it is the same content;
    once design.json or the bio half changes, render draws those figures again."""
    from design.bio.artifact import MuscleArtifact
    from jointlab.report_steps import DrawnFigures, draw_ahead, draw_analysis_ahead, render

    def plain(name):
        value = artifacts[name]
        return value.to_dict() if hasattr(value, "to_dict") else value

    def marked(ahead, text):
        key = next(iter(ahead.figures))
        sig, _ = ahead.figures[key]
        return DrawnFigures(ahead.part, ahead.digest, {key: (sig, ("svg", f"<svg>{text}</svg>"))})

    def page():
        render(_Project(), out=tmp_path, progress=lambda _m: None, drawn=ahead)
        return (tmp_path / "report.html").read_text(encoding="utf-8")

    for name in ("identified", "design", "checks", "muscle"):
        (tmp_path / f"{name}.json").write_text(json.dumps(plain(name)))
    bio = MuscleArtifact.from_dict(copy.deepcopy(artifacts["muscle"])).bio
    ahead = [marked(draw_ahead(tmp_path), "drive-marker"),
             marked(draw_analysis_ahead("bio", bio), "bio-marker")]
    assert "drive-marker" in page() and "bio-marker" in page()
    (tmp_path / "design.json").write_text(json.dumps(plain("design"), indent=1))
    assert "drive-marker" in page()
    (tmp_path / "design.json").write_text(json.dumps({**plain("design"), "project": "other"}))
    assert "drive-marker" not in page() and "bio-marker" in page()
    muscle = copy.deepcopy(plain("muscle"))
    muscle["bio"]["claims"] = muscle["bio"]["claims"][1:]
    (tmp_path / "muscle.json").write_text(json.dumps(muscle))
    assert "bio-marker" not in page()


def test_routh_table_and_region_come_from_design_routh(html, artifacts):
    """The Routh table drawn is the stored one of the torque loop's characteristic polynomial
    (Section 5.3.2); the stored region's boundary is where the closed loop of the stored plant
    (state space) loses stability: eigenvalues just below it stable, just above unstable."""
    from design.drive.artifacts import DesignArtifact

    torque = DesignArtifact.from_dict(artifacts["design"]).torque
    table, region = torque.report.routh.table, torque.report.routh.region
    routh = html[html.index("Routh table of the torque"):]
    routh = routh[:routh.index("</table>")]
    assert f"{table.sign_changes} sign change(s) in the first column — {table.status}" in routh
    cells = re.findall(r'<td class="num[^"]*">([^<]*)</td>', routh)
    assert cells[0] == f"{table.rows[0][0]:.4g}"
    G = torque.report.routh.plant.state_space()
    for k, i_up in list(zip(region.k, region.i_upper, strict=True))[::6]:
        for f, stable in ((0.99, True), (1.01, False)):
            pi = control.ss([[0.0]], [[1.0]], [[f * i_up]], [[k]])
            e = np.linalg.eigvals(control.feedback(control.series(pi, G), 1).A)
            assert (np.max(e.real) < 0) == stable, (k, i_up, f)


def test_sections_say_plainly_what_was_not_run(artifacts):
    from sysid.identified import IdentifiedArtifact

    only = {"identified": IdentifiedArtifact(
        experiments={"friction": artifacts["identified"]["friction"]})}
    html = render_report(only, command="jointlab report p.toml", rendered_at="x")
    for text in ("design.json was not found", "provenance.json was not found",
                 "muscle.json was not found", "No spec checks are available"):
        assert text in html
    assert "Fig. 5.6(b)" in html



@pytest.mark.parametrize("name,bad", [
    ("provenance", {"artifact": "provenance", "version": 1, "logs": [{"columns": [1]}, 5]}),
    ("provenance", {"project": "p", "logs": []}),            # no artifact/version: older
    ("stages", {"artifact": "stages", "version": 2, "stages": [], "design_kind": None}),
    ("stages", {"artifact": "design", "version": 1}),
    ("identified", {"artifact": "identified", "version": 1, "experiments": {"z": [1, 2]}}),
    ("identified", {"friction": {"kind": "friction_steps"}}),   # the format before version 1
    ("design", {"speed": {"open_loop": {"num": [1], "den": [0]}, "verdict": []},
                "impedance": {"omega": [1, 2], "envelopes": [{"lower": [1]}]}}),
    ("checks", {"checks": [{"name": "odd", "pass": None}]}),
    ("muscle", {"surfaces": {"s": {"x": [1], "y": [1], "z": [[None]]}}, "n": 3}),
    ("muscle", {"artifact": "design", "version": 1}),
])
def test_a_typed_artifact_of_another_shape_or_version_is_a_clear_error(name, bad):
    """Typed artifacts are read once at the boundary: a wrong shape, kind or version is an
    ArtifactError naming the artifact (``jointlab report`` exits 2 with it), not a figure that
    silently goes missing."""
    from sysid.errors import ArtifactError

    with pytest.raises(ArtifactError, match=name):
        render_report({name: bad}, command="c", rendered_at="x")


def test_identified_objects_with_nothing_to_draw_give_not_available(artifacts):
    """A typed experiment whose figures have no data (no plateaus, no loops, an empty
    frequency response, validation runs without series) says so figure by figure."""
    import dataclasses

    from sysid.fit_records import FrequencyResponseBand
    from sysid.identified import IdentifiedArtifact

    ident = artifacts["identified"]
    friction, ecm, graybox = ident["friction"], ident[EVIL], ident["graybox"]
    empty = IdentifiedArtifact(experiments={
        "friction": dataclasses.replace(friction, plateaus=dataclasses.replace(
            friction.plateaus, **{k: () for k in ("t_start", "t_end", "omega", "tau",
                                                  "omega_se", "tau_se", "n_samples")})),
        "e": dataclasses.replace(ecm, loops=(), frequency_response=FrequencyResponseBand(
            omega_rad_s=(), magnitude=(), phase_deg=(), n_sigma=2.0)),
        "g": dataclasses.replace(graybox, validation=tuple(
            dataclasses.replace(run, t=(), signals={}) for run in graybox.validation))})
    html = render_report({"identified": empty}, command="c", rendered_at="x")
    sec = html[html.index('<section id="identification"'):]
    sec = sec[:sec.index("</section>")]
    assert sec.count('class="missing"') == 4  # Fig. 5.6(b), Fig. 5.3, ECM(jω), Fig. 5.7
    assert "validation_1.csv, validation_2.csv" in sec and "store no time series" in sec
    assert render_report({"identified": empty}, command="c", rendered_at="x", workers=2) == html


def test_unknown_artifact_name_is_rejected():
    with pytest.raises(ValueError, match="unknown artifact names"):
        render_report({"identifed": {}}, command="c")


# ---- figures -------------------------------------------------------------------------------


def test_svg_text_from_user_strings_is_escaped_by_matplotlib():
    svg = render_svg(lambda axes: axes[0].set_title(cfig.text(EVIL + " $x$")), prefix="t")
    assert "<script" not in svg and "&lt;script&gt;alert(1)&lt;/script&gt;" in svg
    assert "$x$" in svg  # '$' escaped: no mathtext from user text
    assert svg.startswith("<svg") and 'id="t-' in svg and "<?xml" not in svg


def test_bode_marks_the_verdicts_phase_margin(artifacts):
    """The marked φ_M is the design step's number, which agrees with python-control's margin
    on the stored open loop (the continuous speed loop; 0.05 deg: the annotation is rounded to
    0.1 deg)."""
    from design.drive.artifacts import DesignArtifact

    loop = DesignArtifact.from_dict(artifacts["design"]).speed
    pm = loop.verdict.continuous.phase_margin_deg
    _, pm_ctrl, _, _ = control.margin(loop.open_loop["continuous"].state_space())
    assert abs(pm - pm_ctrl) < 0.05
    svg = render_svg(lambda axes: cfig.draw_bode(axes, loop), nrows=2, prefix="b")
    assert f"φ_M = {pm:.1f}°" in svg


def test_friction_figure_draws_the_real_fit(artifacts):
    """The FrictionFit on Table 5.7-like plateaus selects coulomb_viscous (eq. (5.9)) and the
    figure marks it as selected."""
    entry = artifacts["identified"]["friction"]
    assert entry.selected.model == "coulomb_viscous"
    svg = render_svg(lambda axes: ifig.draw_friction(axes[0], entry), prefix="fr")
    assert "coulomb_viscous (selected)" in svg and "plateau means (5.7)" in svg


@pytest.mark.parametrize("draw, nrows", [
    (ifig.draw_friction, 1), (ifig.draw_stiffness, 1), (ifig.draw_hysteresis, 1),
    (ifig.draw_frequency_response, 2), (ifig.draw_validation, 2)])
def test_drawers_raise_nodata_on_empty_input(draw, nrows):
    with pytest.raises(NoData):
        render_svg(lambda axes: draw(axes if nrows > 1 else axes[0], {}), nrows=nrows)


def test_control_drawers_raise_nodata_without_stored_curves(artifacts):
    """A loop evaluated without report data (``with_report=False``) has no curves: the figure
    says so instead of recomputing them."""
    import dataclasses

    from design.drive.artifacts import DesignArtifact
    from design.drive.routh_region import StabilityRegion

    loop = dataclasses.replace(DesignArtifact.from_dict(artifacts["design"]).speed, report=None,
                               firmware=None)
    for draw, nrows in ((cfig.draw_bode, 2), (cfig.draw_root_locus, 1), (cfig.draw_step, 1)):
        with pytest.raises(NoData):
            render_svg(lambda axes, d=draw, n=nrows: d(axes if n > 1 else axes[0], loop),
                       nrows=nrows)
    empty = StabilityRegion(k=(), i_upper=(), status=(), contiguous=(), cross_check=(),
                            max_real_part_at_boundary=(), i_min=0.0, i_max=1.0)
    with pytest.raises(NoData):
        render_svg(lambda axes: cfig.draw_stability_region(axes[0], cfig.RegionPlot(empty)))
    with pytest.raises(NoData):
        render_svg(lambda axes: cfig.draw_impedance(axes[0], cfig.ImpedancePlot(omega=())))


def _empty_muscle_inputs():
    """Each muscle drawer's input with nothing in it (the result objects, empty)."""
    from design.muscle.analysis import ElbowCurves
    from design.muscle.nodes import Regions
    from reports.figures import muscle as mfig

    ec = ElbowCurves(alpha=(), omega=0.0, force_full_activation={}, coactivation=(),
                     stiffness=(), net_torque=(), viscosity=(), viscosity_eq_2_15_as_printed=(),
                     regions=Regions(active_ranges=(), segments=(), region_1=None))
    return {"draw_angle_curves": mfig.AngleCurves(ec, "stiffness", "K"), "draw_forces": ec,
            "draw_regions": (mfig.RegionSetup("x", ec.regions),),
            "draw_heatmaps": mfig.Heatmaps((), (), (), 1),
            "draw_series_panels": mfig.Panels(()), "draw_phase_portraits": ()}


@pytest.mark.parametrize("name, nrows", [
    ("draw_angle_curves", 1), ("draw_forces", 1), ("draw_regions", 1), ("draw_heatmaps", 2),
    ("draw_series_panels", 2), ("draw_phase_portraits", 2)])
def test_muscle_drawers_raise_nodata_on_empty_input(name, nrows):
    from reports.figures import muscle as mfig

    draw, data = getattr(mfig, name), _empty_muscle_inputs()[name]
    with pytest.raises(NoData):
        render_svg(lambda axes: draw(axes if nrows > 1 else axes[0], data), nrows=nrows)


# ---- the report step -----------------------------------------------------------------------


class _Project:
    name = "thesis-drive"


def test_render_step_writes_report_from_artifacts(tmp_path, artifacts):
    from jointlab.report_steps import render
    from sysid.identified import FrictionExperiment, IdentifiedArtifact, Selection
    from sysid.plateaus import PlateauTable
    from sysid.results import FitResult, Param

    fit = FitResult("viscous", (Param("F_vl", 3.5e-4, "N*m*s/rad", stderr=1e-6),), cost=1.0,
                    n_samples=2)
    plateaus = PlateauTable(t_start=(None, None), t_end=(None, None), omega=(-10.0, 10.0),
                            tau=(-3.5e-3, 3.5e-3), omega_se=(None, None), tau_se=(None, None),
                            n_samples=(100, 100))
    ident = IdentifiedArtifact({"friction": FrictionExperiment(
        models={"viscous": fit}, selected=Selection("viscous", "the only model"),
        plateaus=plateaus)})
    (tmp_path / "identified.json").write_text(json.dumps(ident.to_dict()))
    (tmp_path / "checks.json").write_text(json.dumps(artifacts["checks"]))
    messages = []
    path = render(_Project(), out=tmp_path, progress=messages.append)
    assert path == tmp_path / "report.html" and path.is_file()
    text = path.read_text(encoding="utf-8")
    assert "<title>Design report — thesis-drive</title>" in text
    assert "design.json was not found" in text
    assert messages and "identified" in messages[0]
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_render_step_without_artifacts_raises_artifact_error(tmp_path):
    from jointlab.report_steps import render
    from sysid.errors import ArtifactError

    with pytest.raises(ArtifactError, match="run jointlab identify/design first"):
        render(_Project(), out=tmp_path, progress=lambda _: None)
    (tmp_path / "design.json").write_text("{not json")
    with pytest.raises(ArtifactError, match="not valid JSON"):
        render(_Project(), out=tmp_path, progress=lambda _: None)
    assert not (tmp_path / "report.html").exists()


def write_report(folder: Path, html: str) -> Path:
    """Write ``html`` as ``folder/report.html`` (used by the browser test)."""
    path = Path(folder) / "report.html"
    path.write_text(html, encoding="utf-8")
    return path


def test_gearbox_curves_from_parameters_over_the_fitted_torsion_range():
    """sysid.gearbox stores no points: the figure draws τ = k_fs1·θ + k_fs3·θ³ from the
    parameters; at θ = 0.01 rad that is 1800·0.01 + 3e6·1e-6 = 21 N·m (analytic, exact)."""
    from sysid.identified import Selection, StiffnessExperiment
    from sysid.results import FitResult, Param

    rng = {"torsion_range_rad": [-0.01, 0.01]}
    entry = StiffnessExperiment(
        models={"linear": FitResult("linear", (Param("k_fs", 2000.0, "N*m/rad"),), cost=1.0,
                                    n_samples=10, extra=rng),
                "cubic": FitResult("cubic", (Param("k_fs1", 1800.0, "N*m/rad"),
                                             Param("k_fs3", 3e6, "N*m/rad^3")), cost=1.0,
                                   n_samples=10, extra=rng)},
        selected=Selection("cubic", "BIC"), torsion="theta_m/N")
    import matplotlib
    from matplotlib.figure import Figure

    with matplotlib.rc_context({"svg.fonttype": "none"}):
        ax = Figure().subplots()
        ifig.draw_stiffness(ax, entry)
    cubic = next(ln for ln in ax.get_lines() if ln.get_label() == "cubic (selected)")
    assert cubic.get_ydata()[-1] == pytest.approx(21.0, rel=1e-12)
    svg = render_svg(lambda axes: ifig.draw_stiffness(axes[0], entry))
    assert "linear" in svg


# ---- the real pipeline's artifacts ---------------------------------------------------------
#
# tests/data/report_artifacts.json is the output of `jointlab run` on the default project
# (design.drive.loops, design.bio, design.muscle, sysid.elastomer as they write today), trimmed by
# tests/data/trim_artifacts.py: long arrays resampled to 20 points, structure unchanged.

@pytest.fixture(scope="module")
def real():
    """The artifacts with identified.json read into its typed object, as
    :func:`jointlab.report_steps.read_artifacts` does."""
    from sysid.identified import IdentifiedArtifact

    data = json.loads(REAL.read_text(encoding="utf-8"))
    data["identified"] = IdentifiedArtifact.from_dict(data["identified"])
    return data


@pytest.fixture(scope="module")
def real_html(real):
    return render_report(real, command="jointlab run", rendered_at="2026-01-02T03:04:05+00:00")


def _table_after(html: str, caption: str) -> str:
    i = html.index(caption)
    return html[i:html.index("</table>", i)]


def _row(table_html: str, label: str) -> list[str]:
    row = re.search(r"<tr><td>" + re.escape(label) + r"</td>(.*?)</tr>", table_html, re.S)
    assert row, label
    return re.findall(r"<td[^>]*>([^<]*)</td>", row.group(1))


@pytest.mark.slow  # fixture real_html: the real run's artifacts rendered, ~13 s CPU (issue 23)
@pytest.mark.parametrize("loop", ["speed", "torque"])
def test_real_loop_verdict_table_is_filled_for_designed_and_firmware_gains(real, real_html,
                                                                          loop):
    """design.drive.loops stores verdict = {continuous, discrete} and the firmware gains' verdict
    under firmware: every column of the table is filled from those numbers."""
    tab = _table_after(real_html, f"Verdict of the {loop} loop")
    for col in ("designed continuous", "designed discrete", "firmware continuous",
                "firmware discrete"):
        assert f'<th scope="col">{col}</th>' in tab
    for label in ("closed loop (from the poles)", "phase margin φ_M", "upper gain margin",
                  "lower gain margin", "delay margin", "crossover ω_C [rad/s]",
                  "bandwidth (−3 dB closed loop) [rad/s]", "overshoot", "settling time (band)"):
        cells = _row(tab, label)
        assert len(cells) == 4 and "—" not in cells, (label, cells)
    assert _row(tab, "closed loop (from the poles)") == ["STABLE"] * 4
    d = real["design"][loop]
    for who, src in (("designed", d), ("firmware", d["firmware"])):
        for part in ("continuous", "discrete"):
            v = src["verdict"][part]
            assert f"{v['phase_margin_deg']:.4g}° at " in tab, (who, part)
            assert f"{v['crossover_frequency_rad_s']:.4g}" in tab
    # upper/lower labelled: the discrete loops have a finite upper margin, no lower one
    vd = d["verdict"]["discrete"]
    assert f"{vd['gain_margin_upper_db']:.4g} dB at {vd['gain_margin_upper_omega_rad_s']:.3g}" \
        in tab
    assert _row(tab, "lower gain margin")[1] == "∞ (none)"


@pytest.mark.slow  # fixture real_html: the real run's artifacts rendered, ~13 s CPU (issue 23)
def test_real_position_loop_shows_its_grid_verdict(real, real_html):
    pos = real["design"]["position"]
    n = sum(len(r) for r in pos["stable"])
    assert f"{n} of {n} (k_p, d_p) points STABLE" in real_html
    assert "No verdict is stored for the position loop" not in real_html


@pytest.mark.slow  # fixture real_html: the real run's artifacts rendered, ~13 s CPU (issue 23)
def test_real_figures_are_drawn_with_their_thesis_numbers(real_html):
    """Every figure the artifacts hold data for is drawn (the issue's list: ECM loops,
    step responses, Fig. 5.7 (the gray-box record now stores its validation time series),
    Fig. 5.14, the muscle and bio figures); none is missing, and design.json's check_inputs
    (specs and gains, but the check's cache key) is not drawn as a loop."""
    for label in ("Fig. 5.3(a)", "Fig. 5.3(b)", "Fig. 5.6(b)", "Fig. 5.7(a)", "Fig. 5.7(b)",
                  "Fig. 5.11", "Fig. 5.12(b)",
                  "Fig. 5.13 (left)", "Fig. 5.13 (right)", "Fig. 5.14(a)", "Fig. 5.14(b)",
                  "Fig. 2.6", "Fig. 2.7", "Fig. 2.8", "Fig. 2.9", "Fig. 2.10", "Fig. 2.14",
                  "Fig. 3.11", "Fig. 3.13", "Fig. 3.2", "Fig. 3.3", "Fig. 3.8", "Fig. 3.9",
                  "Fig. 4.2", "Fig. 4.9", "Fig. 5.16", "Fig. 5.17", "Fig. 5.18", "Fig. 5.19",
                  "Fig. 5.20", "Fig. 5.21", "Fig. 5.22"):
        assert f'<span class="fignum">{label}</span>' in real_html, label
    assert re.findall(r'class="missing">([^<]*)', real_html) == []
    assert "check_inputs loop" not in real_html
    assert "render-problems" not in real_html


def test_real_ecm_hysteresis_loops_are_the_stored_records(real):
    """sysid.elastomer stores one HysteresisLoop (file, t, theta_s, tau_measured, tau_model)
    per record; Fig. 5.3 draws each unchanged, titled with its file."""
    import matplotlib
    from matplotlib.figure import Figure

    loops = real["identified"]["elastomer"].loops
    assert [lp.file for lp in loops] == ["elastomer_low.csv.gz", "elastomer_high.csv.gz"]
    with matplotlib.rc_context({"svg.fonttype": "none"}):
        ax = Figure().subplots()
        ifig.draw_hysteresis(ax, loops[0])
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    np.testing.assert_array_equal(lines["measured"].get_xdata(), loops[0].theta_s)
    np.testing.assert_array_equal(lines["measured"].get_ydata(), loops[0].tau_measured)
    np.testing.assert_array_equal(lines["ECM model"].get_ydata(), loops[0].tau_model)
    assert ax.get_title() == loops[0].file


@pytest.mark.slow  # fixture real_html: the real run's artifacts rendered, ~13 s CPU (issue 23)
def test_real_fig_5_14_numbers_next_to_the_thesis(real, real_html):
    """pd_above_bio_until_rad_s / bio_controllable_until_rad_s next to the thesis's 60 and
    300 rad/s (Section 5.3.4), both envelopes and the elastomer bound drawn."""
    cmp_ = real["design"]["impedance_comparison"]
    tab = _table_after(real_html, "Fig. 5.14 numbers")
    assert f"{cmp_['pd_above_bio_until_rad_s']:.3g} rad/s" in tab and "60 rad/s" in tab
    assert f"{cmp_['bio_controllable_until_rad_s']:.3g} rad/s" in tab and "300 rad/s" in tab
    svg = real_html[real_html.index("Fig. 5.14(a)") - 200000:real_html.index("Fig. 5.14(a)")]
    svg = svg[svg.rindex("<svg"):]
    for text in ("bio-inspired control on the drive", "elbow model alone (no drive)",
                 "elastomer coupling (passivity bound)"):
        assert text in svg


@pytest.mark.slow  # fixture real_html: the real run's artifacts rendered, ~13 s CPU (issue 23)
def test_real_muscle_section_is_acceptance_numbers_claims_and_figures(real, real_html):
    bio = real["muscle"]["bio"]
    sec = real_html[real_html.index('<section id="muscle"'):]
    sec = sec[:sec.index("</section>")]
    n = len(bio["claims"])
    assert f"{sum(c['holds'] for c in bio['claims'])} of {n} checked claims" in sec
    assert sec.count('<span class="badge">PASS</span>') >= n
    assert "Not reproduced" in sec
    assert sec.count("NOT REPRODUCED</span>") == len(bio["not_reproduced"])
    acc = _table_after(sec, "Acceptance numbers (agrees")
    t41 = real["muscle"]["table_4_1"]
    assert _row(acc, "Table 4.1: a2 for a1 = 0")[:2] == [f"{t41['a2_low']:.3g}", "0.21"]
    assert _row(acc, "Table 4.1: a2 for a1 = 1")[:2] == [f"{t41['a2_high']:.3g}", "0.98"]
    assert "≈ 4×" in acc and "0.796" in acc and "0.68" in acc
    spline = _table_after(sec, "Table 2.5: cubic-spline")
    for k in real["muscle"]["muscle"]["spline_knots"]:
        assert f"<td class=\"num\">{k['m']}</td>" in spline
    # the raw tables are collapsed at the end, after every figure
    assert sec.index("All tables of muscle.json") > sec.rindex('class="fignum"')
    assert sec.index("<details", sec.index("Raw numbers")) < sec.index("table 2 6")


@pytest.mark.slow  # fixture real_html: the real run's artifacts rendered, ~13 s CPU (issue 23)
def test_real_provenance_is_one_mapping_row_per_file(real, real_html):
    logs = real["provenance"]["logs"]
    tab = _table_after(real_html, "Column mapping and units")
    assert tab.count("<tr>") == len(logs) + 1  # header + one row per file
    assert "tau_m [N*m]" in tab or "←" in tab
    main = _table_after(real_html, f"{len(logs)} log files")
    assert logs[0]["sha256"] not in main and logs[0]["sha256"][:12] + "…" in main
    assert logs[0]["sha256"] in real_html  # full hash in the collapsed table


def test_real_bode_draws_the_stored_arrays(real):
    """The Bode curves are the arrays the design stored (report.bode), not re-evaluations."""
    import matplotlib
    from matplotlib.figure import Figure

    from design.drive.artifacts import DesignArtifact

    loop = DesignArtifact.from_dict(real["design"]).speed
    with matplotlib.rc_context({"svg.fonttype": "none"}):
        axes = Figure().subplots(2, 1)
        cfig.draw_bode(axes, loop)
    stored = real["design"]["speed"]["report"]["bode"]["discrete"]
    line = next(ln for ln in axes[0].get_lines() if ln.get_label() == "discrete")
    np.testing.assert_array_equal(line.get_xdata(), stored["omega"])
    np.testing.assert_array_equal(line.get_ydata(), stored["magnitude_db"])


def test_real_root_locus_draws_the_stored_branches(real):
    """The root locus is the design's (design.drive.rootlocus: branches by continuation), for the
    speed loop too: the report has no root-locus algorithm of its own."""
    import matplotlib
    from matplotlib.figure import Figure

    from design.drive.artifacts import DesignArtifact

    for name in ("speed", "torque"):
        loop = getattr(DesignArtifact.from_dict(real["design"]), name)
        with matplotlib.rc_context({"svg.fonttype": "none"}):
            ax = Figure().subplots()
            cfig.draw_root_locus(ax, loop)
        branches = loop.report.root_locus.branches
        drawn = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"][:len(branches)]
        for ln, b in zip(drawn, branches, strict=True):
            np.testing.assert_array_equal(ln.get_xdata(), [z.real for z in b])
            np.testing.assert_array_equal(ln.get_ydata(), [z.imag for z in b])


def test_margin_marks_sit_on_the_drawn_phase_branch():
    """A discrete verdict may give the crossover phase as +237.5° for a curve drawn at
    −122.5° (design.drive.stability unwraps from 0 rad/s): the φ_M bar is moved by 360°."""
    curve = (np.array([10.0, 100.0, 1000.0]), np.array([-100.0, -122.5, -200.0]))
    assert cfig._on_curve(237.5, 100.0, curve) == pytest.approx(-122.5)
    assert cfig._on_curve(-122.5, 100.0, curve) == pytest.approx(-122.5)


@pytest.mark.slow  # fixture real_html: the real run's artifacts rendered, ~13 s CPU (issue 23)
def test_inconsistent_stored_crossings_are_flagged(real, real_html):
    """The stored discrete torque verdict lists a gain crossover at 0.11 rad/s where its own
    stored Bode magnitude is ~80 dB (an inaccurate evaluation in the design step): the report
    shows it as stored and says so."""
    v = real["design"]["torque"]["verdict"]["discrete"]
    low = [g for g in v["gain_crossovers"] if g["omega_rad_s"] < 1.0]
    if not low:
        pytest.skip("the stored verdict no longer has the spurious crossing")
    assert "Inconsistent numbers in the stored torque loop verdict" in real_html
    assert f"gain crossover at {low[0]['omega_rad_s']:.3g} rad/s" in real_html


def test_heatmap_draws_the_angle_by_torque_grid_unchanged():
    """design.muscle stores s_max[angle][torque] (None: torque not reachable): the heat map
    shows it transposed (torque up, angle across), unreachable bins masked, values exact."""
    import matplotlib
    from matplotlib.figure import Figure

    from reports.figures import muscle as mfig

    grid = ((0.1, None, 0.3), (0.4, 0.5, 0.6))  # 2 angles × 3 torques
    with matplotlib.rc_context({"svg.fonttype": "none"}):
        fig = Figure()
        axes = list(fig.subplots(1, 1, squeeze=False).ravel())
        mfig.draw_heatmaps(axes, mfig.Heatmaps((-1.0, 1.0), (-0.5, 0.0, 0.5),
                                               (("max", grid),), 1))
    mesh = axes[0].collections[0]
    arr = np.ma.masked_invalid(mesh.get_array().reshape(3, 2))
    assert arr.mask[1, 0] and not arr.mask[1, 1]
    np.testing.assert_array_equal(arr.filled(np.nan)[[0, 2]], [[0.1, 0.4], [0.3, 0.6]])


def test_malformed_design_json_is_one_clear_error_instead_of_a_crash(real):
    """design.json is read once into its object: a piece of the wrong type, or another format
    version, is one ArtifactError naming the file and the piece (``jointlab report`` exits 2
    with it), never a crash or a half-drawn section."""
    design = copy.deepcopy(real["design"])
    design["speed"]["verdict"] = {"continuous": [], "discrete": {"status": 3}}
    from sysid.errors import ArtifactError

    with pytest.raises(ArtifactError, match=r"design\.json .*VerdictPair\.continuous: expected an "
                       "object for LoopVerdict, got list"):
        render_report({"design": design}, command="c", rendered_at="x")
    newer = dict(real["design"], version=99)
    with pytest.raises(ArtifactError, match="design.json has format version 99, a newer format"):
        render_report({"design": newer}, command="c", rendered_at="x")


@pytest.mark.slow  # figure workers under the signal handlers, ~44 s CPU (issue 23)
def test_parallel_figure_workers_end_without_a_traceback(capfd, artifacts):
    """Under jointlab's signal handlers (every CLI command), the figure pool's workers end
    quietly: they used to inherit the SIGTERM handler and print ``Interrupted: 15`` with a
    traceback when the pool was terminated after the report was drawn."""
    from jointlab.signals import handle_signals

    with handle_signals():
        for _ in range(3):
            render_report(artifacts, command="c", rendered_at="x", workers=2)
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Interrupted" not in err
