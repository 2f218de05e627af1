"""Monte Carlo of the verdicts on dask.distributed: draws up front, chunks as tasks.

Determinism: every draw is made before anything is distributed, from one generator seeded
with ``seed`` (:meth:`UncertainModel.sample`); the draws are cut into fixed chunks of
``chunk`` rows in order, each chunk is one task, and the results are put back in chunk
order. A chunk's numbers depend only on its rows, so the result is the same — bit for bit —
for the serial run, a LocalCluster and a remote cluster of any number of workers.

May import: distributed, numpy, :mod:`design.drive.robust.loops`,
:mod:`design.drive.robust.uncertainty`, :mod:`sysid.errors` and the standard library.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from design.drive.robust.loops import LoopSetup, evaluate
from design.drive.robust.uncertainty import UncertainModel
from sysid.errors import WorkbenchError

Progress = Callable[[str], None]


class SchedulerError(WorkbenchError):
    """The Dask scheduler given cannot be reached."""


def _quiet(_: str) -> None:
    pass


def evaluate_chunk(model: UncertainModel, setup: LoopSetup, values: np.ndarray,
                   bode: Mapping[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """The task: every verdict number for the draws ``values`` (rows); the Bode responses are
    reduced to their envelope (min/max of magnitude and phase) inside the task."""
    out = evaluate(model.models(values), setup, bode=bode)
    for key in [k for k in out if k.endswith(".bode")]:
        H = out.pop(key)
        mag, ph = 20 * np.log10(np.abs(H)), np.degrees(np.unwrap(np.angle(H), axis=1))
        out[key + ".mag_min"], out[key + ".mag_max"] = mag.min(axis=0), mag.max(axis=0)
        out[key + ".phase_min"], out[key + ".phase_max"] = ph.min(axis=0), ph.max(axis=0)
    return out


@dataclass(frozen=True)
class MonteCarloResult:
    """The draws (n, p), every verdict number per draw (``metrics[key]``: (n,)), the Bode
    envelopes (``bode[key]``: (m,)), the scheduler used and the wall time."""

    names: tuple[str, ...]
    values: np.ndarray
    metrics: Mapping[str, np.ndarray]
    bode: Mapping[str, np.ndarray]
    seed: int
    scheduler: str
    n_workers: int
    wall_time_s: float


def _combine(parts: list[dict[str, np.ndarray]]) -> tuple[dict, dict]:
    metrics, bode = {}, {}
    for key in parts[0]:
        if ".bode." in key:
            red = np.minimum if key.endswith("_min") else np.maximum
            bode[key] = red.reduce(np.stack([p[key] for p in parts]), axis=0)
        else:
            metrics[key] = np.concatenate([p[key] for p in parts])
    return metrics, bode


def run(model: UncertainModel, setup: LoopSetup, *, samples: int = 2000, seed: int = 0,
        scheduler: str | None = None, chunk: int = 100, n_workers: int | None = None,
        bode: Mapping[str, np.ndarray] | None = None,
        progress: Progress = _quiet) -> MonteCarloResult:
    """``samples`` draws evaluated as tasks of ``chunk`` draws.

    ``scheduler``: None starts a LocalCluster (``n_workers`` processes, default the CPU count,
    one thread each); ``"serial"`` evaluates in this process without Dask; an address
    (``tcp://HOST:PORT``) uses that running scheduler."""
    if samples < 1:
        raise WorkbenchError(f"--samples must be >= 1, got {samples}")
    t0 = time.perf_counter()
    values = model.sample(samples, seed)
    chunks = [values[a:a + chunk] for a in range(0, samples, chunk)]
    if scheduler == "serial":
        parts = []
        for j, c in enumerate(chunks):
            parts.append(evaluate_chunk(model, setup, c, bode))
            _report(progress, j + 1, len(chunks))
        metrics, env = _combine(parts)
        return MonteCarloResult(model.names, values, metrics, env, seed, "serial", 1,
                                time.perf_counter() - t0)
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    try:
        if scheduler is None:
            nw = n_workers or max(1, min(os.cpu_count() or 1, len(chunks)))
            cluster = LocalCluster(n_workers=nw, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=40)
            client = Client(cluster)
            label = f"LocalCluster({nw} workers)"
        else:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise SchedulerError(f"--scheduler {scheduler}: cannot connect ({exc}); start "
                                     "one with `dask scheduler` and `dask worker ADDRESS`, or "
                                     "omit --scheduler for a local cluster") from None
            label = scheduler
        try:
            nw = len(client.scheduler_info().get("workers", {}))
            m_f = client.scatter(model, broadcast=True)
            s_f = client.scatter(setup, broadcast=True)
            futures = [client.submit(evaluate_chunk, m_f, s_f, c, bode, pure=False)
                       for c in chunks]
            order = {f.key: j for j, f in enumerate(futures)}
            parts: list = [None] * len(futures)
            for done, fut in enumerate(as_completed(futures), start=1):
                parts[order[fut.key]] = fut.result()
                _report(progress, done, len(futures))
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
    metrics, env = _combine(parts)
    return MonteCarloResult(model.names, values, metrics, env, seed, label, nw,
                            time.perf_counter() - t0)


def _report(progress: Progress, done: int, total: int) -> None:
    """One line per 10 % of the chunks."""
    step = max(1, math.ceil(total / 10))
    if done % step == 0 or done == total:
        progress(f"monte carlo: {done}/{total} tasks ({100 * done // total} %)")
