"""Memory (issue 12): a 10-million-row log (≈400 MB of text) loads in well under 2 GB.

The load runs in a fresh interpreter so that its peak resident size (``ru_maxrss``) is the
loader's alone; the file is written with pyarrow (fast) by this process.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.slow

N_ROWS = 10_000_000
LIMIT_MB = 2048

_CHILD = """
import resource, sys
from sysid.data import load_log
log = load_log(sys.argv[1], kind="friction_steps")
assert log.n_samples == int(sys.argv[2]), log.n_samples
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""


def test_ten_million_rows_under_two_gigabytes(tmp_path):
    import pyarrow as pa
    import pyarrow.csv as pacsv

    t = np.arange(N_ROWS) * 1e-3
    table = pa.table({"t": t, "omega_m": np.round(np.sin(t), 6),
                      "tau_m": np.round(0.01 * np.cos(t), 6),
                      "omega_m_ref": np.round(np.sin(t), 3)})
    path = tmp_path / "big.csv"
    pacsv.write_csv(table, path, write_options=pacsv.WriteOptions(quoting_style="none"))
    del table, t
    assert path.stat().st_size > 300e6
    out = subprocess.run([sys.executable, "-c", _CHILD, str(path), str(N_ROWS)],
                         capture_output=True, text=True, check=True,
                         env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                              "PATH": "/usr/bin:/bin"})
    peak_mb = float(out.stdout.strip().splitlines()[-1])
    print(f"peak resident size loading {N_ROWS} rows: {peak_mb:.0f} MB")
    assert peak_mb < LIMIT_MB
