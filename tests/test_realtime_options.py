"""The loop's real-time options: checked at load, refused options are a warning (the loop still runs), and a
busy-polling loop over slcan on a pty gives exactly the outputs of a sleeping one."""

import logging

import numpy as np
import pytest

from imuedge.core.errors import ConfigError
from imuedge.runtime.realtime import RealtimeConfig, apply_realtime_options


@pytest.mark.parametrize("fields, key", [
    ({"cpu": -1}, "realtime.cpu"),
    ({"cpu": True}, "realtime.cpu"),
    ({"fifo_priority": 0}, "realtime.fifo_priority"),
    ({"fifo_priority": 100}, "realtime.fifo_priority"),
    ({"busy_poll_us": -5.0}, "realtime.busy_poll_us"),
    ({"busy_poll_us": float("nan")}, "realtime.busy_poll_us"),
])
def test_a_bad_realtime_value_is_refused_naming_it(fields, key):
    with pytest.raises(ConfigError, match=key):
        RealtimeConfig(**fields)


def test_an_option_that_cannot_be_applied_is_a_warning_and_the_rest_still_apply(caplog):
    with caplog.at_level(logging.WARNING, logger="imuedge.runtime"):
        applied = apply_realtime_options(RealtimeConfig(cpu=100_000, busy_poll_us=200.0))  # no such CPU
    assert applied["cpu"].startswith("not applied") and applied["busy_poll_us"] == "200"
    assert any("realtime.cpu not applied" in r.getMessage() for r in caplog.records)


@pytest.mark.slow
def test_busy_polling_over_slcan_gives_the_same_outputs_as_sleeping(tmp_path):
    pytest.importorskip("onnxruntime")
    from runtime_harness import SHIPPED_AUV_MODEL, auv_recording, loop_on_slcan_pty

    from imuedge.firmware_sim.stream import CanSink, stream_recording

    recording = auv_recording(20.0, seed=41)
    outputs = {}
    for name, realtime in (("sleeping", RealtimeConfig()), ("busy", RealtimeConfig(busy_poll_us=500.0))):
        adapter, loop = loop_on_slcan_pty(SHIPPED_AUV_MODEL, tmp_path / name, deadline_s=1.0, realtime=realtime)
        stream_recording(recording, CanSink(adapter), speed=2.0)
        summary = loop.join()
        adapter.close()
        assert summary["health"]["samples_ok"] == recording.n_samples, summary["health"]
        outputs[name] = loop.recording().extras["rate_out_rad_s"]
        assert set(summary["cpu_us_per_sample"]) >= {"decode", "model_step", "attitude_position", "record",
                                                       "encode_send", "read_parse_and_loop", "total"}
    assert summary["realtime"] == {"busy_poll_us": "500"}  # the pty's descriptor was polled (else "not applied: …")
    np.testing.assert_array_equal(outputs["busy"], outputs["sleeping"])
