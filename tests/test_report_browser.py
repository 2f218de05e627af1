"""The design report in a real browser: headless Chromium (Debian's ``chromium``), driven over
the DevTools protocol on ``--remote-debugging-pipe`` with the standard library only (no
websocket client, no downloaded driver).

Asserted: no console errors or uncaught exceptions (``Runtime.consoleAPICalled`` of type error,
``Runtime.exceptionThrown``, ``Log.entryAdded`` of level error), no JavaScript dialog, every
``<figure>`` and ``<svg>`` has a non-zero rendered size (``getBoundingClientRect``), the verdict
table is visible, a name containing ``<script>alert(1)</script>`` shows as text and no script
element exists. A full-page screenshot is kept (path printed; ``JOINTLAB_SCREENSHOT_DIR`` picks
the folder).

Integrator hook: :func:`test_default_project_report_in_browser` runs the real pipeline on the
default project and checks its ``report.html`` the same way; it skips with "default project
pipeline not available" while :func:`jointlab.runner.run` raises ``NotAvailable``.
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.browser

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-extensions", "--mute-audio", "--hide-scrollbars"]
EVIL = "<script>alert(1)</script>"
TIMEOUT_S = 60.0


def _chromium() -> Path:
    exe = CHROMIUM if CHROMIUM.is_file() else (Path(shutil.which("chromium") or "") or None)
    if exe and exe.is_file():
        return exe
    if os.environ.get("CI"):
        pytest.fail("headless Chromium (/usr/bin/chromium) is required in CI; .ci/run installs "
                    "Debian's chromium package")
    pytest.skip("headless Chromium not installed (/usr/bin/chromium); apt-get install chromium")


class DevTools:
    """A minimal DevTools-protocol client over Chromium's pipe (fd 3 in, fd 4 out; messages
    are JSON texts terminated by NUL)."""

    def __init__(self, exe: Path, user_data_dir: str):
        to_child_r, self._w = os.pipe()
        self._r, from_child_w = os.pipe()

        def wire():  # in the child: put the pipe ends on fds 3 and 4 (via high fds, so
            # that one end already sitting on 3 or 4 is not clobbered)
            a, b = os.dup2(to_child_r, 100), os.dup2(from_child_w, 101)
            os.dup2(a, 3)
            os.dup2(b, 4)

        self.proc = subprocess.Popen(
            [str(exe), *FLAGS, f"--user-data-dir={user_data_dir}", "--remote-debugging-pipe",
             "about:blank"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, preexec_fn=wire, pass_fds=(3, 4))
        os.close(to_child_r)
        os.close(from_child_w)
        self._buf = b""
        self._id = 0
        self.events: list[dict] = []

    def _read_message(self, deadline: float) -> dict:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("no answer from Chromium over the DevTools pipe")
            ready, _, _ = select.select([self._r], [], [], left)
            if ready:
                chunk = os.read(self._r, 1 << 20)
                if not chunk:
                    raise RuntimeError("Chromium closed the DevTools pipe")
                self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def send(self, method: str, params: dict | None = None, *, session: str | None = None):
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            reply = self._read_message(deadline)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, method: str) -> dict:
        for ev in self.events:
            if ev.get("method") == method:
                return ev
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            ev = self._read_message(deadline)
            self.events.append(ev)
            if ev.get("method") == method:
                return ev

    def close(self):
        try:
            self.send("Browser.close")
        except Exception:  # noqa: BLE001 - the browser may already be gone
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
        os.close(self._w)
        os.close(self._r)


def open_page(dt: DevTools, page: Path):
    """A new 1100×900 tab of ``dt`` showing ``page``: (session id, evaluate(expression))."""
    target = dt.send("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = dt.send("Target.attachToTarget", {"targetId": target,
                                                "flatten": True})["sessionId"]
    for domain in ("Page", "Runtime", "Log"):
        dt.send(f"{domain}.enable", session=session)
    dt.send("Emulation.setDeviceMetricsOverride", {"width": 1100, "height": 900,
                                                   "deviceScaleFactor": 1,
                                                   "mobile": False}, session=session)
    dt.send("Page.navigate", {"url": page.resolve().as_uri()}, session=session)
    dt.wait_event("Page.loadEventFired")

    def evaluate(expr):
        res = dt.send("Runtime.evaluate", {"expression": expr, "returnByValue": True},
                      session=session)
        if "exceptionDetails" in res:
            raise RuntimeError(f"evaluation failed: {res['exceptionDetails']}")
        return res["result"].get("value")

    return session, evaluate


def inspect_report(report: Path, screenshot: Path) -> dict:
    """Open ``report`` in headless Chromium; return what the assertions need."""
    exe = _chromium()
    with tempfile.TemporaryDirectory(prefix="jointlab-chromium-") as ud:
        dt = DevTools(exe, ud)
        try:
            session, evaluate = open_page(dt, report)
            facts = evaluate("""(() => {
              const size = e => { const r = e.getBoundingClientRect();
                                  return [r.width, r.height]; };
              const vt = document.getElementById('verdict-table');
              const st = vt ? getComputedStyle(vt) : null;
              const evil = [...document.querySelectorAll('h1, h3, td, li, pre')]
                             .filter(e => e.textContent.includes('<script>alert(1)</script>'))
                             .map(e => e.tagName);
              return {
                figures: [...document.querySelectorAll('figure')].map(size),
                svgs: [...document.querySelectorAll('svg')].map(size),
                verdict: vt ? {size: size(vt), display: st.display,
                               visibility: st.visibility, top: vt.getBoundingClientRect().top,
                               rows: vt.querySelectorAll('tbody tr').length} : null,
                scripts: document.querySelectorAll('script').length,
                evil: evil,
                height: document.documentElement.scrollHeight,
                scroll_width: document.documentElement.scrollWidth,
              };
            })()""")
            height = min(int(facts["height"]), 16000)
            dt.send("Emulation.setDeviceMetricsOverride", {"width": 1100, "height": height,
                                                           "deviceScaleFactor": 1,
                                                           "mobile": False}, session=session)
            shot = dt.send("Page.captureScreenshot", {"format": "png"}, session=session)
            screenshot.parent.mkdir(parents=True, exist_ok=True)
            screenshot.write_bytes(base64.b64decode(shot["data"]))
            print(f"report screenshot: {screenshot}")
            errors = []
            for ev in dt.events:
                m, p = ev.get("method"), ev.get("params", {})
                if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                    errors.append(f"console.{p['type']}: {p.get('args')}")
                elif m == "Runtime.exceptionThrown":
                    errors.append(f"exception: {p.get('exceptionDetails', {}).get('text')}")
                elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                    errors.append(f"log: {p['entry'].get('text')} ({p['entry'].get('url')})")
                elif m == "Page.javascriptDialogOpening":
                    errors.append(f"dialog opened: {p.get('message')}")
            facts["errors"] = errors
            return facts
        finally:
            dt.close()


def _screenshot_dir(tmp_path: Path) -> Path:
    return Path(os.environ.get("JOINTLAB_SCREENSHOT_DIR") or tmp_path)


def check_report_in_browser(report: Path, screenshot: Path, *, evil_expected: bool) -> dict:
    facts = inspect_report(report, screenshot)
    assert facts["errors"] == []
    assert facts["figures"], "the report has no figures"
    for kind in ("figures", "svgs"):
        for i, (w, h) in enumerate(facts[kind]):
            assert w > 0 and h > 0, f"{kind}[{i}] renders with size {w}x{h}"
    v = facts["verdict"]
    assert v is not None, "no verdict table"
    assert v["display"] != "none" and v["visibility"] == "visible"
    assert v["size"][0] > 0 and v["size"][1] > 0 and v["rows"] > 0
    assert facts["scripts"] == 0
    if evil_expected:
        assert "H3" in facts["evil"] and "TD" in facts["evil"] and "H1" in facts["evil"]
    assert screenshot.stat().st_size > 10_000
    return facts


@pytest.mark.slow  # headless Chromium on a whole report, ~20 s CPU (issue 23)
def test_fixture_report_in_browser(tmp_path):
    """The report of the fixture artifacts (all sections, evil names) in headless Chromium."""
    _chromium()
    from test_report import make_artifacts, write_report

    from reports.html import render_report

    html = render_report(make_artifacts(np.random.default_rng(20261213)),
                         command="jointlab report project.toml", rendered_at="2026-01-02")
    report = write_report(tmp_path, html)
    facts = check_report_in_browser(report, _screenshot_dir(tmp_path) / "report_fixture.png",
                                    evil_expected=True)
    assert len(facts["figures"]) >= 15
    assert facts["verdict"]["rows"] == html.count("</tr>", html.index('id="verdict-table"'),
                                                  html.index("</table>",
                                                             html.index('id="verdict-table"'))
                                                  ) - 1


@pytest.mark.slow  # headless Chromium on a whole report, ~20 s CPU (issue 23)
def test_real_artifacts_report_in_browser(tmp_path):
    """The report of the trimmed real artifacts (tests/data/report_artifacts.json: what
    ``jointlab run`` writes today) in headless Chromium: every figure has a size, nothing is
    wider than the 1100 px viewport."""
    _chromium()
    from test_report import REAL, write_report

    from reports.html import render_report

    html = render_report(json.loads(REAL.read_text(encoding="utf-8")), command="jointlab run",
                         rendered_at="2026-01-02")
    report = write_report(tmp_path, html)
    facts = check_report_in_browser(report, _screenshot_dir(tmp_path) / "report_real.png",
                                    evil_expected=False)
    assert len(facts["figures"]) >= 35
    assert facts["scroll_width"] <= 1100  # the 1100 px viewport: nothing overflows sideways


@pytest.mark.slow
def test_default_project_report_in_browser(tmp_path):
    """Integrator hook: ``jointlab run`` on the default project, then its report.html."""
    _chromium()
    from jointlab import pipeline, runner
    from sysid.errors import ProjectError

    try:
        project = pipeline.load(None)
    except ProjectError as exc:
        pytest.skip(f"default project pipeline not available: {exc}")
    out = tmp_path / "out" / project.name
    try:
        runner.run(project, out=out)
    except pipeline.NotAvailable as exc:
        pytest.skip(f"default project pipeline not available: {exc}")
    check_report_in_browser(out / "report.html",
                            _screenshot_dir(tmp_path) / "report_default_project.png",
                            evil_expected=False)
