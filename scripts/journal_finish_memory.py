"""Peak memory of turning a long run's journal into its recording: the whole recording built first (as
``imuedge recover`` builds it, for the MCAP too) against each column streamed a chunk at a time (what a run's end
does).

Usage: python scripts/journal_finish_memory.py [MINUTES] [RATE_HZ]   (default: 10 min at 500 Hz, 300,000 rows)
Each way runs in a fresh process; the figure is the process's peak resident set (VmHWM) and what it added.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def write_journal(folder: Path, rows: int, period_s: float) -> Path:
    """A journal laid out as the runtime writes it (its header, 1-s chunks), written here in one go."""
    from imuedge.core.recording_journal import chunk_bytes, journal_header
    from imuedge.runtime.run_recorder import _COLUMN, _FIELDS, ROW_WIDTH

    path = folder / "run.imurec.journal"
    rng = np.random.default_rng(0)
    chunk = int(round(1.0 / period_s))
    with open(path, "wb") as f:
        f.write(journal_header("runtime", 1.0 / period_s, period_s, dict(_FIELDS), {}))
        for start in range(0, rows, chunk):
            n = min(chunk, rows - start)
            block = np.zeros((n, ROW_WIDTH))
            block[:, _COLUMN["sample_index"]] = np.arange(start, start + n)[:, None]
            block[:, _COLUMN["gyr_in_rad_s"]] = rng.normal(0.0, 0.1, (n, 3))
            block[:, _COLUMN["acc_in_m_s2"]] = (0.0, 0.0, 9.81)
            block[:, _COLUMN["quat_out"]] = (1.0, 0.0, 0.0, 0.0)
            block[:, _COLUMN["latency_s"]] = 1e-4
            block[:, _COLUMN["sent"]] = 1.0
            block[:, _COLUMN["mag_in_uT"]] = np.nan
            f.write(chunk_bytes(block))
    return path


_WAYS = {
    "whole": "from imuedge.core.recording_file import write_recording\n"
             "from imuedge.runtime.run_recorder import recover_from_journal\n"
             "write_recording(recover_from_journal(J)[0], OUT)",
    "by_column": "from imuedge.runtime.run_recorder import write_recording_from_journal\n"
                 "write_recording_from_journal(J, OUT)",
}
_MEASURE = ("import sys\nfrom imuedge.core.proc_status import proc_status_mb\nJ, OUT = sys.argv[1], sys.argv[2]\n"
            "import imuedge.runtime.run_recorder, imuedge.core.recording_file\nbefore = proc_status_mb('VmHWM')\n"
            "{way}\nprint(before, proc_status_mb('VmHWM'))")


def main() -> None:
    minutes = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    rate_hz = float(sys.argv[2]) if len(sys.argv) > 2 else 500.0
    rows = int(minutes * 60 * rate_hz)
    with tempfile.TemporaryDirectory() as tmp:
        journal = write_journal(Path(tmp), rows, 1.0 / rate_hz)
        print(f"journal: {rows:,} rows ({minutes:g} min at {rate_hz:g} Hz), {journal.stat().st_size / 1e6:.0f} MB")
        outputs = {}
        for name, way in _WAYS.items():
            out = Path(tmp) / f"{name}.imurec.npz"
            result = subprocess.run([sys.executable, "-c", _MEASURE.format(way=way), str(journal), str(out)],
                                    capture_output=True, text=True, check=True)
            before, peak = map(float, result.stdout.split())
            outputs[name] = out.read_bytes()
            print(f"{name:10s} peak RSS {peak:6.0f} MB ({peak - before:+6.0f} MB over the {before:.0f} MB before it)")
        print("same bytes:", outputs["whole"] == outputs["by_column"])


if __name__ == "__main__":
    main()
