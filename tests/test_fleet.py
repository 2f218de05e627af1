"""``jointlab fleet`` end to end on a generated fleet of 12 drives with three planted faults
(docs/fleet.md): acceptance, the corrupt log's error, the truth sidecars, a real
``dask scheduler`` + ``dask worker`` cluster on 127.0.0.1, the cache keys, and fleet.html in
headless Chromium.

The fleet is generated and run once per module (short end-of-line records: a drive identifies
in about a second on an idle core).
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
import pytest

from jointlab.cli import main
from jointlab.fleet.config import load_fleet
from jointlab.fleet.run import plan, run_fleet
from jointlab.synthetic_fleet import generate_fleet

N_DRIVES, SEED = 12, 7


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """The generated fleet, run once through the CLI on a local cluster."""
    root = tmp_path_factory.mktemp("fleet")
    generate_fleet(root / "fleet", n=N_DRIVES, seed=SEED)
    truths = {p.parent.name: json.loads(p.read_text())
              for p in sorted((root / "fleet" / "drives").glob("*/truth.json"))}
    out = root / "out"
    rc = main(["fleet", str(root / "fleet" / "fleet.toml"), "--out", str(out)])
    return {"root": root, "file": root / "fleet" / "fleet.toml", "out": out, "rc": rc,
            "truths": truths, "json": json.loads((out / "fleet.json").read_text()),
            "table": pd.read_parquet(out / "fleet.parquet")}


def _by_fault(fleet, fault):
    return [name for name, t in fleet["truths"].items() if t["fault"] == fault]


@pytest.mark.slow  # tens of seconds of CPU (issue 23: the fast inner loop)
def test_fleet_fails_exactly_the_faulty_drives(fleet):
    assert fleet["rc"] == 1
    status = {d["drive"]: d["status"] for d in fleet["json"]["drives"]}
    assert len(status) == N_DRIVES
    failed = sorted(n for n, s in status.items() if s == "fail")
    assert failed == sorted(_by_fault(fleet, "friction_3x") + _by_fault(fleet, "soft_elastomer"))
    reasons = {d["drive"]: " ".join(d["reasons"]) for d in fleet["json"]["drives"]}
    (dry,), (soft,) = _by_fault(fleet, "friction_3x"), _by_fault(fleet, "soft_elastomer")
    assert "friction.F_vd" in reasons[dry] and "friction.F_vs" in reasons[dry]
    assert "elastomer.k1" in reasons[soft]
    assert fleet["json"]["n_failed"] == 2 and fleet["json"]["n_errors"] == 1


@pytest.mark.slow  # fixture fleet: 12 drives identified, ~70 s CPU (issue 23)
def test_corrupt_log_is_an_error_with_its_file_and_line(fleet):
    (bad,) = _by_fault(fleet, "corrupt_log")
    truth = fleet["truths"][bad]["files"]["friction.csv"]
    row = fleet["table"].set_index("drive").loc[bad]
    assert row["status"] == "error"
    path = fleet["root"] / "fleet" / "drives" / bad / "friction.csv"
    assert str(path) in row["error"]
    # the file's line, and no cell content (messages quote no file content: docs/robustness.md)
    assert f"line {truth['corrupt_line']}" in row["error"] and "non-numeric" in row["error"]
    assert "#VALUE!" not in row["error"]
    assert [s for s in fleet["table"]["status"] if s == "error"] == ["error"]


@pytest.mark.slow  # fixture fleet: 12 drives identified, ~70 s CPU (issue 23)
def test_good_drives_are_within_three_sigma_of_their_truth(fleet):
    table = fleet["table"].set_index("drive")
    checked = 0
    for name, truth in fleet["truths"].items():
        if truth["fault"] is not None:
            continue
        for param, true in truth["params"].items():
            value, se = table.loc[name, param], table.loc[name, f"{param}.stderr"]
            if pd.isna(se):  # held in the fit (not identifiable from the record)
                continue
            assert abs(value - true) < 3 * se, (name, param, value, true, se)
            checked += 1
    assert checked >= 9 * 10


@pytest.mark.slow  # fixture fleet: 12 drives identified, ~70 s CPU (issue 23)
def test_the_faulty_drives_are_the_outliers(fleet):
    out = fleet["json"]["outliers"]
    faulty = set(_by_fault(fleet, "friction_3x") + _by_fault(fleet, "soft_elastomer"))
    assert set(out["flagged"]) == faulty
    good = [d for d, t in fleet["truths"].items() if t["fault"] is None]
    assert max(out["d2"][d] for d in good) < out["threshold_d2"]


@pytest.mark.slow  # fixture fleet: 12 drives identified, ~70 s CPU (issue 23)
def test_outputs_one_row_per_drive(fleet):
    table = fleet["table"]
    assert list(table["drive"]) == sorted(fleet["truths"])
    for col in ("serial", "batch", "date", "status", "accepted", "reason", "outlier",
                "mahalanobis_d2", "friction.F_vd", "friction.F_vd.stderr", "elastomer.k1",
                "check.speed.phase_margin (discrete)", "check.speed.phase_margin (discrete).pass"):
        assert col in table.columns, col
    csv = pd.read_csv(fleet["out"] / "fleet.csv")
    assert list(csv["drive"]) == list(table["drive"])
    for d in fleet["json"]["drives"]:
        if d["status"] != "error":
            assert (fleet["out"] / d["report"]).is_file()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask() -> str:
    exe = Path(sys.executable).parent / "dask"
    return str(exe) if exe.is_file() else shutil.which("dask")


@pytest.mark.slow  # fixture fleet: 12 drives identified, ~70 s CPU (issue 23)
def test_real_dask_cluster_gives_identical_fleet_parquet(fleet, tmp_path):
    """A `dask scheduler` and a `dask worker` (2 processes) on 127.0.0.1, started here and
    torn down in the finally block."""
    port = _free_port()
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED="False")  # docs/fleet.md
    procs = []
    try:
        procs.append(subprocess.Popen([_dask(), "scheduler", "--host", "127.0.0.1",
                                       "--port", str(port), "--no-dashboard"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        procs.append(subprocess.Popen([_dask(), "worker", f"tcp://127.0.0.1:{port}",
                                       "--nworkers", "2", "--nthreads", "1", "--no-dashboard",
                                       "--host", "127.0.0.1"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from dask.distributed import Client

        deadline = time.monotonic() + 120
        with Client(f"tcp://127.0.0.1:{port}", timeout="60s") as client:
            while len(client.scheduler_info()["workers"]) < 2:
                assert time.monotonic() < deadline, "the dask workers did not come up"
                time.sleep(0.5)
        out = tmp_path / "out"
        rc = main(["fleet", str(fleet["file"]), "--out", str(out),
                   "--scheduler", f"tcp://127.0.0.1:{port}"])
        assert rc == 1
        pd.testing.assert_frame_equal(pd.read_parquet(out / "fleet.parquet"), fleet["table"])
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


@pytest.mark.slow  # fixture fleet: 12 drives identified, ~70 s CPU (issue 23)
def test_changed_log_recomputes_exactly_that_drive(fleet, tmp_path):
    shutil.copytree(fleet["root"] / "fleet", tmp_path / "fleet")
    shutil.copytree(fleet["out"], tmp_path / "out")
    path = tmp_path / "fleet" / "fleet.toml"
    f = load_fleet(path)
    before, hits = plan(f, tmp_path / "out", command="test")
    assert all(h is not None for h in hits)  # moved folders keep their keys
    good = next(d for d, t in fleet["truths"].items() if t["fault"] is None)
    log = tmp_path / "fleet" / "drives" / good / "elastomer_high.csv"
    lines = log.read_text().splitlines(keepends=True)
    cells = lines[100].split(",")
    cells[-1] = f"{float(cells[-1]) + 1e-4:.9g}\n"
    lines[100] = ",".join(cells)
    log.write_text("".join(lines))
    after, hits = plan(f, tmp_path / "out", command="test")
    changed = [a.name for a, b in zip(after, before, strict=True) if a.key != b.key]
    assert changed == [good]
    assert [t.name for t, h in zip(after, hits, strict=True) if h is None] == [good]
    result = run_fleet(path, out=tmp_path / "out", n_workers=1)
    assert result.computed == (good,)
    stored = json.loads((tmp_path / "out" / "drives" / good / "result.json").read_text())
    assert stored["key"] == dict((t.name, t.key) for t in after)[good]
    again = run_fleet(path, out=tmp_path / "out")
    assert again.computed == ()


def _bad_fleet_files(text: str) -> dict[str, tuple[str, str]]:
    """Broken variants of a fleet file and the message each must give."""
    return {
        "typo": (text.replace("[drives]\nglob", "[drives]\nglobb"), "did you mean 'glob'"),
        "experiment": (text.replace('"friction.F_vd"', '"frction.F_vd"'),
                       "did you mean 'friction'"),
        "param": (text.replace('"friction.F_vd"', '"friction.F_vx"'),
                  "did you mean 'friction.F_v"),
        "nothing": (text.replace('glob = "drives/drive_*"', 'glob = "drives/nope_*"'),
                    "matches no folder"),
    }


def _exits_2_with_one_line(path: Path, out: Path, name: str, message: str, capsys) -> None:
    capsys.readouterr()
    rc = main(["fleet", str(path), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, name
    assert err[-1].startswith("error: ") and message in err[-1], (name, err[-1])
    assert "Traceback" not in "\n".join(err)


@pytest.mark.slow  # fixture fleet: 12 drives identified, ~70 s CPU (issue 23)
def test_bad_fleet_files_exit_2_with_one_line(fleet, tmp_path, capsys):
    text = fleet["file"].read_text()
    cases = _bad_fleet_files(text)
    shutil.copytree(fleet["out"], tmp_path / "out")
    for name, (body, message) in cases.items():
        path = fleet["file"].parent / f"bad_{name}.toml"
        path.write_text(body)
        try:
            _exits_2_with_one_line(path, tmp_path / "out", name, message, capsys)
        finally:
            path.unlink()


def test_bad_fleet_file_is_one_line_before_any_drive_runs(tmp_path, capsys):
    """The fast set's ``jointlab fleet`` test (issue 23): the broken fleet files of the test
    above exit 2 with one line before any drive is identified (one empty drive folder and the
    generator's template suffice), and write nothing."""
    from jointlab.synthetic_fleet import FLEET, TEMPLATE

    (tmp_path / "template").mkdir()
    (tmp_path / "template" / "project.toml").write_text(TEMPLATE)
    (tmp_path / "drives" / "drive_01").mkdir(parents=True)
    for name, (body, message) in _bad_fleet_files(FLEET.format(n=1, seed=0, meta="")).items():
        path = tmp_path / f"bad_{name}.toml"
        path.write_text(body)
        _exits_2_with_one_line(path, tmp_path / "out", name, message, capsys)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow  # fixture fleet: 12 drives identified, ~70 s CPU (issue 23)
@pytest.mark.browser
def test_fleet_html_in_browser(fleet):
    """fleet.html in headless Chromium: no errors, figures with a size, the acceptance table
    failures first, the outlier drives marked; a screenshot is kept."""
    from test_report_browser import DevTools, _chromium, open_page

    exe = _chromium()
    report = fleet["out"] / "fleet.html"
    shot_dir = Path(os.environ.get("JOINTLAB_SCREENSHOT_DIR") or fleet["root"])
    with tempfile.TemporaryDirectory(prefix="jointlab-chromium-") as ud:
        dt = DevTools(exe, ud)
        try:
            session, evaluate = open_page(dt, report)
            facts = evaluate("""(() => {
              const size = e => { const r = e.getBoundingClientRect();
                                  return [r.width, r.height]; };
              const rows = [...document.querySelectorAll('#acceptance-table tbody tr')];
              return {
                rows: rows.map(r => [r.id, r.className,
                                     getComputedStyle(r.querySelector('.badge-outlier') || r)
                                       .visibility,
                                     !!r.querySelector('.badge-outlier')]),
                figures: [...document.querySelectorAll('figure svg')].map(size),
                links: [...document.querySelectorAll('#acceptance-table a')]
                         .map(a => a.getAttribute('href')),
                scripts: document.querySelectorAll('script').length,
                height: document.documentElement.scrollHeight,
              };
            })()""")
            dt.send("Emulation.setDeviceMetricsOverride", {
                "width": 1100, "height": min(int(facts["height"]), 16000),
                "deviceScaleFactor": 1, "mobile": False}, session=session)
            png = dt.send("Page.captureScreenshot", {"format": "png"}, session=session)
            shot = shot_dir / "fleet.png"
            shot.write_bytes(base64.b64decode(png["data"]))
            print(f"fleet screenshot: {shot}")
            errors = [ev for ev in dt.events if ev.get("method") == "Runtime.exceptionThrown"
                      or (ev.get("method") == "Log.entryAdded"
                          and ev["params"]["entry"].get("level") == "error")]
        finally:
            dt.close()
    assert errors == []
    assert facts["scripts"] == 0
    assert len(facts["figures"]) >= 3 and all(w > 0 and h > 0 for w, h in facts["figures"])
    statuses = [cls.split()[0] for _, cls, _, _ in facts["rows"]]
    assert statuses == sorted(statuses, key=["error", "fail", "pass"].index)
    marked = {rid.removeprefix("drive-") for rid, cls, vis, badge in facts["rows"]
              if badge and "outlier" in cls and vis == "visible"}
    assert marked == set(_by_fault(fleet, "friction_3x") + _by_fault(fleet, "soft_elastomer"))
    assert len(facts["links"]) == N_DRIVES - 1
    assert shot.stat().st_size > 10_000


@pytest.mark.slow  # generates a 4-drive fleet, ~7 s CPU (issue 23)
def test_datasets_generate_fleet_cli(tmp_path, capsys):
    assert main(["datasets", "generate", "--fleet", "3", "--out", str(tmp_path / "x")]) == 2
    assert "--fleet" in capsys.readouterr().err
    assert main(["datasets", "generate", "--fleet", "4", "--seed", "3",
                 "--out", str(tmp_path / "f")]) == 0
    f = load_fleet(tmp_path / "f" / "fleet.toml")
    assert [d.name for d in f.drives] == [f"drive_{i:02d}" for i in range(1, 5)]
    faults = [json.loads((d.folder / "truth.json").read_text())["fault"] for d in f.drives]
    assert sorted(x for x in faults if x) == ["corrupt_log", "friction_3x", "soft_elastomer"]
    assert {d.batch for d in f.drives} and all(d.date.startswith("2026-12-") for d in f.drives)
