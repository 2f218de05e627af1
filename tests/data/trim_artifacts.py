"""Make ``tests/data/report_artifacts.json``: the real artifacts of ``jointlab run`` on the
default project, trimmed to a small fixture with the same structure.

Every list of numbers (or of lists) longer than ``N`` is resampled to ``N`` entries by the same
index rule, so arrays that belong together (ω with |L| and phase, t with y, a grid with its
axes) stay aligned; lists of records (claims, specs) and short lists (coefficients, poles) are
kept whole; absolute paths inside the repository become relative to it; ``identified`` stays the
whole artifact (kind, format version, experiments), read back as the report reads it. Usage::

    python tests/data/trim_artifacts.py OUT_DIR_OF_JOINTLAB_RUN
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

N = 20
REPO_PREFIX = str(Path(__file__).resolve().parents[2]) + "/"
NAMES = ("provenance", "identified", "design", "checks", "muscle")


def trim(value, n: int = N, *, curve: bool = False):
    """``value`` with long lists resampled; numbers inside resampled curves rounded to 4
    significant digits (plotting precision), every other number kept exact (transfer-function
    coefficients of high order need all their digits)."""
    if isinstance(value, dict):
        return {k: trim(v, n) for k, v in value.items()}
    if isinstance(value, list):
        long = len(value) > 16 and not any(isinstance(v, dict | str) for v in value)
        if len(value) > n and long:
            idx = [round(i * (len(value) - 1) / (n - 1)) for i in range(n)]
            value = [value[i] for i in idx]
        return [trim(v, n, curve=curve or long) for v in value]
    if isinstance(value, float) and curve:
        return float(f"{value:.4g}")
    if isinstance(value, str) and value.startswith(REPO_PREFIX):
        return value[len(REPO_PREFIX):]   # the fixture names files relative to the repository
    return value


def main(folder: str) -> None:
    out = {}
    for name in NAMES:
        path = Path(folder) / f"{name}.json"
        if path.is_file():
            out[name] = trim(json.loads(path.read_text()))
    if "provenance" in out:
        out["provenance"]["project_text"] = out["provenance"].get("project_text", "")[:400]
    target = Path(__file__).with_name("report_artifacts.json")
    target.write_text(json.dumps(out, separators=(",", ":"), ensure_ascii=False) + "\n")
    print(f"wrote {target} ({target.stat().st_size // 1024} kB)")


if __name__ == "__main__":
    main(sys.argv[1])
