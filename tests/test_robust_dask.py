"""Monte Carlo on dask.distributed: a real `dask scheduler` and two `dask worker` processes on
127.0.0.1 give the same draws' numbers as a LocalCluster and the serial run for one seed, and
the gate runs through them (docs/robust.md, "Determinism")."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from design.drive.plant import PIGains
from design.drive.robust import montecarlo
from design.drive.robust.loops import LoopSetup
from design.drive.robust.uncertainty import uncertain_model
from jointlab import pipeline
from jointlab.cli import main
from jointlab.design_steps import _specs, drive_model_for_design
from sysid.identified import IdentifiedArtifact

PROJECT = str(pipeline.DEFAULT_PROJECT)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster():
    """`dask scheduler` + 2 `dask worker` (1 thread each) on 127.0.0.1, torn down after."""
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "dask"]
    procs = []
    try:
        procs.append(subprocess.Popen(dask + ["scheduler", "--host", "127.0.0.1", "--port",
                                              str(port), "--no-dashboard"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        for _ in range(2):
            procs.append(subprocess.Popen(dask + ["worker", addr, "--nthreads", "1",
                                                  "--nworkers", "1", "--no-dashboard",
                                                  "--host", "127.0.0.1"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client

        deadline = time.monotonic() + 120
        while True:
            try:
                with Client(addr, timeout="5s") as c:
                    c.wait_for_workers(2, timeout=120)
                break
            except (OSError, TimeoutError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        yield addr
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs[::-1]:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.fixture(scope="module")
def identified_path(tmp_path_factory):
    out = tmp_path_factory.mktemp("ident")
    return pipeline.identify(pipeline.load(None), out=out)


@pytest.mark.slow  # a dask scheduler + worker cluster, ~20-60 s CPU (issue 23)
def test_same_numbers_serial_localcluster_and_remote(cluster, identified_path):
    ident = IdentifiedArtifact.from_dict(json.loads(identified_path.read_text()))
    project = pipeline.load(None)
    model, sources = drive_model_for_design(project, ident)
    ss, ts, _ = _specs(project)
    setup = LoopSetup(PIGains(0.00312, 0.312), PIGains(10, 300), ss, ts)
    um = uncertain_model(model, sources, ident)
    kw = dict(samples=60, seed=42, chunk=15)
    serial = montecarlo.run(um, setup, scheduler="serial", **kw)
    local = montecarlo.run(um, setup, scheduler=None, n_workers=2, **kw)
    remote = montecarlo.run(um, setup, scheduler=cluster, **kw)
    assert remote.n_workers == 2 and local.n_workers == 2
    for r in (local, remote):
        assert np.array_equal(r.values, serial.values)
        for key, v in serial.metrics.items():
            assert np.array_equal(r.metrics[key], v, equal_nan=True), key
    q = [np.quantile(r.metrics["speed.continuous.phase_margin_deg"], [0.05, 0.5, 0.95])
         for r in (serial, local, remote)]
    assert np.array_equal(q[0], q[1]) and np.array_equal(q[0], q[2])


@pytest.mark.slow  # a dask scheduler + worker cluster, ~20-60 s CPU (issue 23)
def test_gate_through_the_remote_cluster(cluster, identified_path, tmp_path):
    args = ["check", PROJECT, "--identified", str(identified_path), "--confidence", "0.95",
            "--samples", "40", "--seed", "5"]
    assert main(args + ["--scheduler", cluster, "--json", str(tmp_path / "r" / "c.json")]) == 0
    assert main(args + ["--json", str(tmp_path / "l" / "c.json")]) == 0
    remote = json.loads((tmp_path / "r" / "c.json").read_text())["checks"]
    local = json.loads((tmp_path / "l" / "c.json").read_text())["checks"]
    assert [(r["bound"], r["p_pass"]) for r in remote] == [(r["bound"], r["p_pass"])
                                                           for r in local]
    rob = json.loads((tmp_path / "r" / "robust.json").read_text())
    assert rob["monte_carlo"]["scheduler"] == cluster and rob["monte_carlo"]["workers"] == 2


@pytest.mark.slow  # waits for the connect timeout to an unreachable scheduler: ~11 s
def test_unreachable_scheduler_is_one_error_line(identified_path, capsys):
    port = _free_port()
    rc = main(["check", PROJECT, "--identified", str(identified_path), "--confidence", "0.9",
               "--samples", "20", "--scheduler", f"tcp://127.0.0.1:{port}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err[-1].startswith("error: --scheduler") and "Traceback" not in "".join(err)
