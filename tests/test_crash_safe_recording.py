"""The runtime recording survives the process: ``imuedge run`` (its own process, slcan on a pty from the
firmware node in another) is killed with SIGKILL mid-run; its journal holds every sample up to the last
second, ``imuedge recover`` turns it into a recording, its MCAP is finished by the writer process, and memory
does not hold the run."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from runtime_harness import SHIPPED_AUV_MODEL, auv_recording, save, start_node  # noqa: E402

ROWS_BEFORE_KILL = 1800  # the 1,500-sample rest window caught up, then 3 s of live samples


def _runtime_config(tmp_path, link):
    config = tmp_path / "runtime.yaml"
    config.write_text(f"""model: {SHIPPED_AUV_MODEL}
source:
  transport: can
  can: {{interface: slcan, channel: {link}, options: {{sleep_after_open: 0, tty_baudrate: 3000000}}}}
estimator: {{deadline_s: 1.0}}
log: {{recording: {tmp_path / "run.imurec.npz"}, mcap: {tmp_path / "run.mcap"}, status: {tmp_path / "status.json"},
  status_every_s: 0.5}}
stop: {{idle_exit_s: 30}}
""")
    return config


@pytest.mark.slow
def test_a_killed_run_leaves_a_journal_that_recovers_all_but_the_last_second(tmp_path):
    from imuedge.core.recording_file import read_recording
    from imuedge.core.recording_journal import read_journal

    recording = auv_recording(60.0, seed=21)
    replay = save(recording, tmp_path / "replay.imurec.npz")
    link = tmp_path / "slcan"
    node = start_node(["--replay", str(replay), "--interface", "slcan-pty", "--link", str(link), "--speed", "1",
                       "--linger-s", "5"], link)
    runtime = subprocess.Popen([sys.executable, "-m", "imuedge.cli", "run", "--config", str(_runtime_config(tmp_path, link)),
                                "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    journal = tmp_path / "run.imurec.journal"
    try:
        deadline = time.monotonic() + 150  # a fresh venv's first start compiles every module: allow for it
        while time.monotonic() < deadline:  # until the runtime is past its 15-s rest window, in real time
            time.sleep(0.5)
            if journal.is_file() and len(read_journal(journal)[1]["sample_index"]) >= ROWS_BEFORE_KILL:
                break
        time.sleep(0.3)
        _, before_kill = read_journal(journal)
        os.kill(runtime.pid, signal.SIGKILL)
        runtime.wait(timeout=10)
    finally:
        for proc in (runtime, node):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert not (tmp_path / "run.imurec.npz").exists()  # it never reached its clean exit
    status = json.loads((tmp_path / "status.json").read_text())  # written atomically: whole, at most 0.5 s old
    assert status["state"] == "running" and status["health"]["samples_ok"] >= ROWS_BEFORE_KILL - 100, status
    _, rows = read_journal(journal)
    n = len(rows["sample_index"])
    assert n >= len(before_kill["sample_index"]) >= ROWS_BEFORE_KILL
    _finished_mcap_sample_indices(tmp_path / "run.mcap")  # the orphaned MCAP writer is done with its file
    # the unit's Restart=on-failure starts the run again; nothing arrives (the node is gone) and it exits idle
    restarted = subprocess.run([sys.executable, "-m", "imuedge.cli", "run", "--config", str(_runtime_config(tmp_path, link)),
                                "--set", "stop.idle_exit_s=1", "--json"], capture_output=True, text=True, timeout=120)
    killed = [p for p in tmp_path.glob("run.*.imurec.journal")]
    assert len(killed) == 1, sorted(p.name for p in tmp_path.iterdir())
    journal = killed[0]
    tag = journal.name.removeprefix("run.").removesuffix(".imurec.journal")
    assert f"imuedge recover {journal}" in restarted.stderr, restarted.stderr
    assert json.loads(restarted.stdout[restarted.stdout.index("{"):])["earlier_run_unrecovered_journal"] == str(journal)
    assert (tmp_path / f"status.{tag}.json").is_file() and (tmp_path / f"run.{tag}.mcap").is_file()
    assert np.array_equal(read_journal(journal)[1]["sample_index"], rows["sample_index"])  # untouched by the restart
    out = subprocess.run([sys.executable, "-m", "imuedge.cli", "recover", str(journal)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    recovered = read_recording(tmp_path / f"run.{tag}.imurec.npz")
    assert recovered.n_samples == n  # every journalled row, exactly as journalled
    assert np.array_equal(recovered.extras["sample_index"], rows["sample_index"])
    assert np.array_equal(recovered.gyr_rad_s, rows["gyr_in_rad_s"])
    assert np.all(np.diff(recovered.extras["sample_index"]) >= 1)
    # real IMU values, the wire's quantisation apart (a loaded machine may hold-fill some: every row is one of them)
    assert np.max(np.abs(recovered.gyr_rad_s)) <= np.max(np.abs(recording.gyr_rad_s)) + 2e-4
    # the MCAP: the writer process outlived the runtime and finished the file with the rows handed to it, the
    # journal's first rows (at most the two chunks in flight at the kill are missing: 100 rows each at 100 Hz)
    mcap_rows = _finished_mcap_sample_indices(tmp_path / f"run.{tag}.mcap")
    assert n - 200 <= len(mcap_rows) <= n
    assert np.array_equal(mcap_rows, rows["sample_index"][: len(mcap_rows)])
    # and the complete MCAP, every journalled row, rebuilt from the journal
    out = subprocess.run([sys.executable, "-m", "imuedge.cli", "recover", str(journal), "--out", str(tmp_path / "whole.mcap")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert np.array_equal(_finished_mcap_sample_indices(tmp_path / "whole.mcap"), rows["sample_index"])
    print(f"killed at {len(before_kill['sample_index'])}+ journalled rows; after the restart its journal ({journal.name}) "
          f"recovered {recovered.n_samples} of {n} rows, its own MCAP kept {len(mcap_rows)}, the rebuilt MCAP {n}")


def _finished_mcap_sample_indices(path, wait_s: float = 30.0) -> np.ndarray:
    """/imuedge/sample's sample indices, once the file ends with MCAP's closing magic (the orphaned writer
    finishes it when its pipe closes)."""
    from mcap.reader import make_reader

    deadline = time.monotonic() + wait_s
    while not (path.is_file() and path.read_bytes().endswith(b"\x89MCAP0\r\n")) and time.monotonic() < deadline:
        time.sleep(0.2)
    with open(path, "rb") as fh:
        return np.array([json.loads(m.data)["sample_index"] for _, c, m in make_reader(fh).iter_messages(topics=["/imuedge/sample"])])


def test_a_journal_cut_mid_row_is_read_up_to_its_last_whole_row(tmp_path):
    from imuedge.core.recording_journal import read_journal
    from imuedge.runtime.run_recorder import ROW_WIDTH, RunRecorder
    from imuedge.runtime.sample_output import SampleOutput

    recorder = RunRecorder(tmp_path / "r.imurec.npz", 0.002)
    output = SampleOutput()
    for k in range(1234):
        output.sample_index = k
        recorder.add(output, None)
    recorder.close_journal()
    with open(recorder.journal_path, "ab") as f:
        f.write(np.zeros(ROW_WIDTH // 2).tobytes())  # the crash cut the last row short
    _, rows = read_journal(recorder.journal_path)
    assert np.array_equal(rows["sample_index"], np.arange(1234))


def test_an_unwritable_recording_path_is_refused_at_start_up(tmp_path):
    from imuedge.core.errors import ConfigError
    from imuedge.runtime.run_recorder import RunRecorder

    blocked = tmp_path / "file"
    blocked.write_text("")
    with pytest.raises(ConfigError, match="log.recording: cannot write"):
        RunRecorder(blocked / "run.imurec.npz", 0.01)


def test_the_status_file_ends_with_the_run_summary_and_an_unwritable_one_is_refused_at_start_up(tmp_path):
    from imuedge.core.errors import ConfigError
    from imuedge.runtime.status_file import StatusFile

    (tmp_path / "file").write_text("x")  # a file where the status file's directory would go
    with pytest.raises(ConfigError, match=r"log.status: cannot write .*nowhere"):
        StatusFile(tmp_path / "file" / "nowhere" / "status.json", 1.0, dict, print)
    calls = []
    status = StatusFile(tmp_path / "status.json", 0.05, lambda: {"health": {"samples_ok": len(calls)}}, calls.append)
    first = json.loads((tmp_path / "status.json").read_text())
    assert first["state"] == "starting" and first["pid"] == os.getpid() and first["every_s"] == 0.05
    status.start()
    time.sleep(0.3)
    assert json.loads((tmp_path / "status.json").read_text())["state"] == "running"
    status.stop({"health": {"samples_ok": 123}})
    final = json.loads((tmp_path / "status.json").read_text())
    assert final["state"] == "finished" and final["health"] == {"samples_ok": 123} and final["updated_unix_s"] >= first["updated_unix_s"]
    assert calls == []  # no write failed


def test_a_stalled_disk_costs_buffers_not_rows_until_the_bound_then_rows_are_counted(tmp_path, monkeypatch):
    """fsync blocked: the recorder allocates more chunk buffers (no row lost) up to MAX_CHUNK_BUFFERS, then leaves
    whole chunks out and counts them; once the disk moves again every kept row is in the recording."""
    import threading

    import numpy as np

    import imuedge.runtime.run_recorder as rr
    from imuedge.core.recording_file import read_recording

    released = threading.Event()
    real_fsync = rr.os.fsync
    monkeypatch.setattr(rr.os, "fsync", lambda fd: (released.wait(30), real_fsync(fd)))
    monkeypatch.setattr(rr, "MAX_CHUNK_BUFFERS", 8)
    recorder = rr.RunRecorder(tmp_path / "run.imurec.npz", period_s=0.01)
    from imuedge.runtime.sample_output import SampleOutput

    output = SampleOutput()
    rows = recorder.chunk_rows
    for i in range(6 * rows):  # more chunks than CHUNK_BUFFERS, fewer than the bound: nothing lost
        output.sample_index = i
        recorder.add(output, None)
    assert recorder.dropped_rows == 0 and len(recorder._buffers) > rr.CHUNK_BUFFERS
    for i in range(6 * rows, 12 * rows):  # past the bound: whole chunks left out, counted
        output.sample_index = i
        recorder.add(output, None)
    assert recorder.dropped_rows > 0 and recorder.dropped_rows % rows == 0 and len(recorder._buffers) == 8
    released.set()
    recorder.finish({})
    kept = read_recording(tmp_path / "run.imurec.npz")
    assert kept.n_samples == 12 * rows - recorder.dropped_rows
    assert np.array_equal(kept.extras["sample_index"][: 6 * rows], np.arange(6 * rows))


def _journal_of(tmp_path, rows: int):
    """A journal as the runtime writes it (100-row chunks at 100 Hz), closed as a kill would leave it."""
    import numpy as np

    from imuedge.runtime.run_recorder import RunRecorder
    from imuedge.runtime.sample_output import SampleOutput

    recorder = RunRecorder(tmp_path / "run.imurec.npz", 0.01)
    output = SampleOutput()
    for k in range(rows):
        output.sample_index = k
        output.gyr_in_rad_s[:] = (0.01 * k, 0.0, 0.0)
        recorder.add(output, None)
    recorder.close_journal()
    return recorder.journal_path, np


@pytest.mark.parametrize("damage, kept, why", [
    ("append", 1000, "bytes that are not a chunk after chunk 10"),  # 5,000 random bytes after a whole journal
    ("flip", 400, "chunk 5 fails its checksum"),  # 200 bytes flipped inside the 5th chunk
    ("tear", 900, "chunk 10 cut short"),  # a power cut in the middle of the last chunk's write
])
def test_recover_keeps_exactly_the_whole_chunks_before_the_damage_and_says_so(tmp_path, capsys, damage, kept, why):
    from imuedge.cli import main
    from imuedge.core.recording_file import read_recording
    from imuedge.runtime.run_recorder import ROW_WIDTH

    journal, np = _journal_of(tmp_path, 1000)
    data = bytearray(journal.read_bytes())
    header_bytes = data.index(b"\n") + 1
    chunk = 12 + 100 * ROW_WIDTH * 8  # its head and 100 rows of float64
    if damage == "append":
        data += np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8).tobytes()
    elif damage == "flip":
        start = header_bytes + 4 * chunk + 500
        data[start:start + 200] = bytes(b ^ 0xFF for b in data[start:start + 200])
    else:
        del data[header_bytes + 9 * chunk + 700:]
    journal.write_bytes(bytes(data))
    assert main(["recover", str(journal), "--out", str(tmp_path / "back.imurec.npz")]) == 0
    err = capsys.readouterr().err
    assert f"kept the {kept} rows" in err and why in err, err
    back = read_recording(tmp_path / "back.imurec.npz")
    assert back.n_samples == kept
    np.testing.assert_array_equal(back.extras["sample_index"], np.arange(kept))
    assert np.max(np.abs(back.gyr_rad_s)) <= 0.01 * (kept - 1) + 1e-12  # nothing from the damaged bytes


def test_recover_rebuilds_the_runs_mcap_from_the_journal(tmp_path, capsys):
    """Where the MCAP writer was killed with the run, the journal gives the whole MCAP back: the mcap library's
    indexed reader reads every journalled sample, and the readers take it as the runtime's recording."""
    from mcap.reader import make_reader

    from imuedge.cli import main
    from imuedge.train.datasets.load import iter_recordings

    journal, np = _journal_of(tmp_path, 1000)
    assert main(["recover", str(journal), "--out", str(tmp_path / "back.mcap")]) == 0
    with open(tmp_path / "back.mcap", "rb") as fh:
        reader = make_reader(fh)
        counts = reader.get_summary().statistics.channel_message_counts
        topics = {c.id: c.topic for c in reader.get_summary().channels.values()}
    assert {topics[i]: n for i, n in counts.items()}["/imuedge/sample"] == 1000
    (back,) = iter_recordings(tmp_path / "back.mcap")
    np.testing.assert_array_equal(back.extras["sample_index"], np.arange(1000))
    np.testing.assert_allclose(back.gyr_rad_s[:, 0], 0.01 * np.arange(1000))


def test_on_a_full_disk_the_status_file_is_rewritten_in_its_own_blocks(tmp_path, monkeypatch):
    """Where the temporary file of an atomic write cannot be made (ENOSPC), the status is written over the file's own
    padded blocks: it keeps saying how the run goes instead of "starting" for the whole run."""
    import errno

    import imuedge.runtime.status_file as status_file

    errors = []
    status = status_file.StatusFile(tmp_path / "status.json", 1.0, lambda: {"health": {"samples_ok": 7}}, errors.append)

    def disk_full(path, text):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(status_file, "write_text_atomic", disk_full)
    status.write("running")
    assert errors == []
    content = (tmp_path / "status.json").read_text()
    assert len(content) == status_file.STATUS_BYTES
    now = json.loads(content)
    assert now["state"] == "running" and now["health"] == {"samples_ok": 7}


def test_the_journal_becomes_the_same_file_one_column_at_a_time(tmp_path):
    """The run's end writes its recording column by column from the journal (memory: a few columns, not the run):
    the same bytes as building the whole recording first — with rows out of order and implausible ones left out,
    magnetometer readings on some rows, positions not yet known and outputs not sent."""
    from imuedge.core.recording_file import read_recording, write_recording
    from imuedge.runtime.run_recorder import RunRecorder, recover_from_journal, write_recording_from_journal
    from imuedge.runtime.sample_output import SampleOutput

    recorder = RunRecorder(tmp_path / "run.imurec.npz", 0.002, meta={"model": "m"})
    output, rng = SampleOutput(), np.random.default_rng(3)
    for k in range(2345):
        output.sample_index = k if k != 1000 else 999  # one repeated index: out of order
        output.gyr_in_rad_s[:] = rng.normal(0.0, 0.1, 3) if k != 1500 else (np.inf, 0.0, 0.0)  # one implausible
        output.acc_in_m_s2[:] = (0.0, 0.0, 9.81)
        output.quat_wxyz[:] = (1.0, 0.0, 0.0, 0.0)
        output.position_known = k > 100
        output.position_m[:] = (0.01 * k, 0.0, 0.0)
        output.mag_in_uT[:] = (20.0, 0.0, -40.0) if k % 10 == 0 else np.nan
        recorder.add(output, 1e-4 if k % 2 else None)
    recorder.close_journal()
    meta = {"health": {"mode": "running"}}
    recording, _, left_out = recover_from_journal(recorder.journal_path, meta)
    whole = write_recording(recording, tmp_path / "whole.imurec.npz")
    streamed, n, _, streamed_left_out = write_recording_from_journal(recorder.journal_path, tmp_path / "streamed.imurec.npz",
                                                                     meta)
    assert left_out == streamed_left_out == {"implausible_input": 1, "out_of_order": 1} and n == 2343
    assert streamed.read_bytes() == whole.read_bytes()
    back = read_recording(streamed)
    assert back.mag_uT is not None and back.extras["sent"].dtype == bool and back.extras["latency_s"].min() == -1.0
