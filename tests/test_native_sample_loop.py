"""The compiled sample loop (runtime/native/sample_loop.c) inside ``VehicleLoop.run``: it takes the usual samples,
stops at ``stop.max_samples`` exactly, keeps the loop's timers (the heartbeat), busy-polls as the Python waiter
does, records every row, and gives the outputs of the pure-Python path; a model step it cannot judge (late) is
handed back and finished by Python with the same bytes, counts and recording."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("onnxruntime")
pytest.importorskip("pymavlink")

from runtime_harness import LoopThread  # noqa: E402
from test_native_mavlink_path import DPI_MODEL, _assert_same_run, _run, _stream, _uav_recording  # noqa: E402


def _mavlink_run(tmp_path, sample_path: str, max_samples: int, busy_poll_us: float = 0.0):
    """(summary, recording, HEARTBEATs seen): the recording streamed as a node at twice real time over a pty into
    ``imuedge run``'s loop in a thread, stopped by ``stop.max_samples``."""
    from imuedge.core.protocol.mavlink_frames import new_mavlink
    from imuedge.firmware_sim.pty_link import PtyLink
    from imuedge.firmware_sim.stream import MavlinkSink, stream_recording
    from imuedge.runtime.realtime import RealtimeConfig
    from imuedge.runtime.runtime_config import (
        EstimatorConfig,
        LogConfig,
        MavlinkSourceConfig,
        RuntimeConfig,
        SourceConfig,
        StopConfig,
    )

    tmp_path.mkdir(parents=True, exist_ok=True)
    port = PtyLink(tmp_path / "mav")
    cfg = RuntimeConfig(model=str(DPI_MODEL), sample_path=sample_path,
                        source=SourceConfig(transport="mavlink", mavlink=MavlinkSourceConfig(device=str(tmp_path / "mav"))),
                        estimator=EstimatorConfig(deadline_s=1.0), stop=StopConfig(max_samples=max_samples, idle_exit_s=2.0),
                        log=LogConfig(recording=str(tmp_path / "r.imurec.npz")), realtime=RealtimeConfig(busy_poll_us=busy_poll_us))
    loop = LoopThread(cfg).start()
    received = bytearray()

    class _Node:  # the node's end: what the loop writes back is kept, to count its heartbeats
        def write(self, data: bytes) -> None:
            port.write(data)

        def read_available(self) -> bytes:
            data = port.read_available()
            received.extend(data)
            return data

    stream_recording(_uav_recording(6.1, seed=47), MavlinkSink(_Node()), speed=2.0)  # 50 samples past the stop
    summary = loop.join()
    received.extend(port.read_available())
    port.close()
    heartbeats = sum(m.get_type() == "HEARTBEAT" for m in new_mavlink(None, 1, 1).parse_buffer(bytes(received)) or [])
    return summary, loop.recording(), heartbeats


def test_the_compiled_loop_keeps_the_loops_stop_timers_and_outputs(native_library, tmp_path):
    max_samples = 3000  # of 3050 streamed: the first 1000 are the rest window
    runs = {name: _mavlink_run(tmp_path / name, path, max_samples, busy_poll_us)
            for name, path, busy_poll_us in (("python", "python", 0.0), ("compiled", "native", 0.0),
                                             ("compiled_busy_poll", "native", 300.0))}
    for name, (summary, recording, heartbeats) in runs.items():
        health = summary["health"]
        assert health["samples_ok"] == max_samples, (name, health)  # stopped at the sample, not a health period later
        assert recording.n_samples == max_samples and summary["recording_dropped_rows"] == 0, name
        assert health["outputs_sent"] == max_samples - 1000, (name, health)
        assert heartbeats >= 1, name  # the health timer went on while C took the samples
        faults = {k: v for k, v in health.items() if k in ("lost_samples", "duplicate", "time_jump", "step_failed") and v}
        assert not faults, (name, faults)
    for name in ("compiled", "compiled_busy_poll"):
        summary = runs[name][0]
        compiled = summary["compiled_loop"]
        assert compiled["samples"] >= 0.9 * summary["health"]["outputs_sent"], compiled
        # each hand-back says why: on a clean stream only a DPI-LSTM window's end (every 40th frame, composed in
        # Python), a full journal chunk and frames that are no sample
        by_reason = compiled["events_handed_back_by_reason"]
        assert sum(by_reason.values()) == compiled["events_handed_back"] and by_reason["dpi_window"] > 0, compiled
        assert set(by_reason) <= {"dpi_window", "chunk_full", "not_a_sample"}, compiled
        assert summary["latency_us"]["n"] == summary["health"]["outputs_sent"]
        for key in ("rate_out_rad_s", "quat_out", "position_out_m"):
            np.testing.assert_array_equal(runs[name][1].extras[key], runs["python"][1].extras[key], err_msg=f"{name} {key}")
    assert runs["compiled_busy_poll"][0]["realtime"]["busy_poll_us"] == "300"
    assert runs["python"][0]["compiled_loop"] is None


def _late_from_the_first_compiled_sample(first_late: list):
    """prepare(loop) for the native run: every step is late (a deadline of 0 ns, below what a config takes) from the
    first sample the compiled loop is given; its index goes into ``first_late``."""
    def prepare(loop) -> None:
        compiled, run = loop._compiled, loop._compiled.run

        def run_late(*args):
            if not first_late:
                first_late.append(loop.estimator.state.sample_index + 1)
                loop.estimator._deadline_ns = 0
            return run(*args)
        compiled.run = run_late
    return prepare


def _late_from(first_late: int):
    """prepare(loop) for the Python run: every step is late from sample ``first_late`` on."""
    def prepare(loop) -> None:
        est = loop.estimator
        on_sample = est.on_sample

        def on_sample_late(sample):
            if est.state.sample_index + sample.periods_since_last >= first_late:
                est._deadline_ns = 0
            return on_sample(sample)
        est.on_sample = on_sample_late
    return prepare


def test_a_late_step_is_handed_back_and_finished_as_python_finishes_it(native_library, tmp_path):
    """From the first sample the compiled loop takes, every step misses its deadline: the compiled loop hands that
    sample back after its step, Python finishes it (fallback, counted) and the run goes on on the Python path (mode
    fallback) — the same bytes, counts and recording as the Python path with the same steps late."""
    chunks = _stream(_uav_recording(4.0, seed=45), hostile=False)
    first_late: list = []
    native_run = _run(DPI_MODEL, chunks, "native", tmp_path / "native", prepare=_late_from_the_first_compiled_sample(first_late))
    python_run = _run(DPI_MODEL, chunks, "python", tmp_path / "python", prepare=_late_from(first_late[0]))
    assert native_run[1]["compiled_loop"]["steps_handed_back"] == 1, native_run[1]["compiled_loop"]
    health = native_run[1]["health"]
    assert health["deadline_miss"] == python_run[1]["health"]["deadline_miss"] > 500
    wrote_python, summary_python, rec_python = python_run
    wrote_native, summary_native, rec_native = native_run
    assert wrote_python == wrote_native
    for key in ("rate_out_rad_s", "quat_out", "position_out_m", "fallback"):
        np.testing.assert_array_equal(rec_python.extras[key], rec_native.extras[key], err_msg=key)
    assert {k: v for k, v in summary_python["health"].items() if k != "stale"} == \
        {k: v for k, v in summary_native["health"].items() if k != "stale"}


def test_the_clean_stream_goes_through_the_compiled_loop(native_library, tmp_path):
    """The identical-bytes run, with the share the compiled loop took: every live sample but the few after a hand-back."""
    chunks = _stream(_uav_recording(5.0, seed=44), hostile=False)
    python_run = _run(DPI_MODEL, chunks, "python", tmp_path / "python")
    native_run = _run(DPI_MODEL, chunks, "native", tmp_path / "native")
    _assert_same_run(python_run, native_run)
    compiled = native_run[1]["compiled_loop"]
    assert compiled["samples"] >= 0.95 * native_run[1]["health"]["outputs_sent"], compiled
    assert compiled["steps_handed_back"] == 0
