"""A run's logs are its own and its time is the sensor's: an earlier run's files are moved aside (never
overwritten), retention bounds them, recover keeps only rows in order from a checked header, a disk fault is
said in the summary, and the recording's t_s is the MCAP's stamps after an outage."""

import json
import logging
import os

import numpy as np
import pytest

from imuedge.cli import main
from imuedge.runtime.run_logs import earlier_runs, set_aside_earlier_run
from imuedge.runtime.runtime_config import LogConfig


def _log_config(tmp_path, keep_runs=20):
    return LogConfig(recording=str(tmp_path / "run.imurec.npz"), mcap=str(tmp_path / "run.mcap"),
                     status=str(tmp_path / "status.json"), keep_runs=keep_runs)


def _leave_a_killed_run(tmp_path, mtime_s):
    for name in ("run.imurec.journal", "run.mcap", "status.json"):
        (tmp_path / name).write_text(name)
        os.utime(tmp_path / name, (mtime_s, mtime_s))


def test_an_earlier_killed_run_is_moved_aside_under_one_run_name_and_said(tmp_path, caplog):
    _leave_a_killed_run(tmp_path, 1_700_000_000)
    with caplog.at_level(logging.INFO, "imuedge.runtime"):
        moved = set_aside_earlier_run(_log_config(tmp_path))
    assert moved.tag == "20231114T221320Z"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.20231114T221320Z.imurec.journal", "run.20231114T221320Z.mcap",
                                                          "status.20231114T221320Z.json"]
    assert (tmp_path / "run.20231114T221320Z.mcap").read_text() == "run.mcap"  # moved, not copied or emptied
    assert f"imuedge recover {tmp_path / 'run.20231114T221320Z.imurec.journal'}" in caplog.text
    # the same second again: its own name, nothing overwritten
    _leave_a_killed_run(tmp_path, 1_700_000_000)
    assert set_aside_earlier_run(_log_config(tmp_path)).tag == "20231114T221320Z-2"
    assert len(list(tmp_path.iterdir())) == 6
    assert set_aside_earlier_run(_log_config(tmp_path)) is None  # free paths: nothing to move


def test_retention_keeps_the_newest_runs_and_removes_recovered_ones_first(tmp_path, caplog):
    cfg = _log_config(tmp_path, keep_runs=2)
    for i in range(3):  # three killed runs, the oldest recovered (its recording beside its journal)
        _leave_a_killed_run(tmp_path, 1_700_000_000 + 60 * i)
        set_aside_earlier_run(_log_config(tmp_path, keep_runs=100))
    oldest = earlier_runs({"journal": tmp_path / "run.imurec.journal"})[0]
    oldest_journal = oldest.files["journal"]
    (oldest_journal.parent / oldest_journal.name.replace(".imurec.journal", ".imurec.npz")).write_text("recovered")
    _leave_a_killed_run(tmp_path, 1_700_000_000 + 600)  # a fourth, moved now: four runs, two kept
    with caplog.at_level(logging.WARNING, "imuedge.runtime"):
        set_aside_earlier_run(cfg)
    from imuedge.runtime.run_logs import configured_logs

    kept = [run.tag for run in earlier_runs(configured_logs(cfg))]
    # the recovered one (…221320Z) went first, then the oldest unrecovered (…221420Z), said; the newest stay
    assert oldest.tag == "20231114T221320Z" and kept == ["20231114T221520Z", "20231114T222320Z"], kept
    assert "never recovered (" in caplog.text and "20231114T221420Z" in caplog.text


def _journal(tmp_path, sample_index, header_edit=None):
    """A journal written by the runtime's recorder, its sample_index column as given, its header edited."""
    from imuedge.runtime.run_recorder import RunRecorder
    from imuedge.runtime.sample_output import SampleOutput

    recorder = RunRecorder(tmp_path / "r.imurec.npz", 0.01)
    output = SampleOutput()
    for index in sample_index:
        output.sample_index = index
        recorder.add(output, None)
    recorder.close_journal()
    path = recorder.journal_path
    if header_edit:
        data = path.read_bytes()
        end = data.index(b"\n")
        header = json.loads(data[:end])
        header_edit(header)
        path.write_bytes(json.dumps(header).encode() + data[end:])
    return path


def test_recover_keeps_only_rows_in_order_and_says_how_many_it_cut(tmp_path, capsys):
    from imuedge.core.recording_file import read_recording

    index = list(range(500))
    index[100] = 50  # backwards
    index[200] = 1e300  # a jump no outage makes
    index[300] = 299  # repeated
    path = _journal(tmp_path, index)
    assert main(["recover", str(path), "--out", str(tmp_path / "back.imurec.npz")]) == 0
    assert "3 rows left out: their sample_index" in capsys.readouterr().err
    back = read_recording(tmp_path / "back.imurec.npz")
    expected = [i for i in range(500) if i not in (100, 200, 300)]
    np.testing.assert_array_equal(back.extras["sample_index"], expected)
    np.testing.assert_array_equal(back.t_s, np.array(expected) * 0.01)  # t_s is sample_index × period


@pytest.mark.parametrize("edit, says", [
    (lambda h: h.update(period_s=0), "period_s is 0"),
    (lambda h: h.update(period_s=-0.01, rate_hz=-100.0), "period_s is -0.01"),
    (lambda h: h.update(rate_hz="100"), "rate_hz is '100'"),
    (lambda h: h["columns"].pop("quat_out"), "column 'quat_out'"),
    (lambda h: h.update(rate_hz=50.0), "disagree"),
])
@pytest.mark.parametrize("out", ["back.imurec.npz", "back.mcap"])
def test_recover_refuses_a_header_that_is_not_a_runs_in_one_line(tmp_path, capsys, edit, says, out):
    path = _journal(tmp_path, range(200), edit)
    assert main(["recover", str(path), "--out", str(tmp_path / out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and "Traceback" not in err, err
    assert not (tmp_path / out).exists()


def test_recover_to_an_unwritable_path_is_one_error_line(tmp_path, capsys):
    path = _journal(tmp_path, range(200))
    for out in ("/proc/x.mcap", "/proc/x.imurec.npz"):
        assert main(["recover", str(path), "--out", out]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "/proc/x" in err, err


def test_a_disk_fault_mid_run_is_said_with_the_rows_journalled_and_the_recover_command(tmp_path, monkeypatch, caplog):
    """The journal's disk fills after 9 chunks: the summary counts the rows the journal holds (what recover gets back)
    and the rows never written, says the command, and the run is not a pass."""
    import errno

    import can
    from runtime_harness import SHIPPED_AUV_MODEL, LoopThread, auv_recording, runtime_config

    import imuedge.runtime.run_recorder as rr
    from imuedge.firmware_sim.stream import CanSink, stream_recording
    from imuedge.runtime.vehicle_loop import run_failures

    real_chunk_bytes, calls = rr.chunk_bytes, []

    def chunk_bytes_until_full(rows):  # the 10th chunk's write finds the disk full
        calls.append(len(rows))
        if len(calls) > 9:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_chunk_bytes(rows)

    monkeypatch.setattr(rr, "chunk_bytes", chunk_bytes_until_full)
    cfg = runtime_config(SHIPPED_AUV_MODEL, tmp_path, channel="disk-full", deadline_s=1.0)
    cfg.log.mcap = str(tmp_path / "run.mcap")
    loop = LoopThread(cfg).start()
    bus = can.Bus(interface="virtual", channel="disk-full")
    stream_recording(auv_recording(25.0, seed=4), CanSink(bus), speed=0)
    with caplog.at_level(logging.ERROR, "imuedge.runtime"):
        summary = loop.join()
    bus.shutdown()
    failed = summary["recording_failed"]
    assert summary["samples_recorded"] == failed["rows_in_journal"] >= 900
    assert summary["recording_dropped_rows"] > 0
    assert summary["samples_recorded"] + summary["recording_dropped_rows"] == summary["health"]["samples_ok"]
    journal = tmp_path / "runtime.imurec.journal"
    assert f"imuedge recover {journal}" in failed["recover"] and "--out" in failed["recover"]
    assert run_failures(summary) and "imuedge recover" in caplog.text
    monkeypatch.undo()  # room on the disk again
    assert main(["recover", str(journal), "--out", str(tmp_path / "back.imurec.npz")]) == 0
    from imuedge.core.recording_file import read_recording

    assert read_recording(tmp_path / "back.imurec.npz").n_samples == failed["rows_in_journal"]


@pytest.mark.slow
def test_after_an_outage_the_recordings_time_is_its_mcaps_stamps(tmp_path):
    """A 5.25-s silence of the node (CAN, real time): sample_index moves on by the outage, and the recording's t_s
    equals the MCAP's stamps row for row (both sample_index × period)."""
    import can
    from runtime_harness import SHIPPED_AUV_MODEL, LoopThread, auv_recording, runtime_config

    from imuedge.firmware_sim.faults import FaultConfig
    from imuedge.firmware_sim.stream import CanSink, stream_recording
    from imuedge.train.datasets.load import iter_recordings

    cfg = runtime_config(SHIPPED_AUV_MODEL, tmp_path, channel="outage", deadline_s=1.0, rest_calibration="off",
                         idle_exit_s=8.0)
    cfg.log.mcap = str(tmp_path / "run.mcap")
    loop = LoopThread(cfg).start()
    bus = can.Bus(interface="virtual", channel="outage")
    stream_recording(auv_recording(14.0, seed=6), CanSink(bus), speed=1.0,
                     faults=FaultConfig(silence_at_s=4.0, silence_s=5.25))
    loop.join()
    bus.shutdown()
    out = loop.recording()
    index = out.extras["sample_index"]
    assert np.max(np.diff(index)) >= 500  # the outage is in the index …
    np.testing.assert_allclose(out.t_s, index * 0.01, atol=1e-12)  # … and in t_s
    (mcap,) = iter_recordings(tmp_path / "run.mcap")
    np.testing.assert_array_equal(mcap.extras["sample_index"], index)
    np.testing.assert_allclose(mcap.t_s, out.t_s, atol=1e-6)
