"""``imuedge bench``'s runtime rows over MAVLink 2 and J1939: the firmware node plays the flight controller (or a J1939
IMU behind an slcan adapter) on a pty, the runtime (compiled and pure-Python sample paths) and scripts/naive_loop.py
read it in real time, side by side."""

from __future__ import annotations

import argparse

import pytest

pytest.importorskip("onnxruntime")
pytest.importorskip("pymavlink")

from runtime_harness import SHIPPED_AUV_MODEL  # noqa: E402

MODELS = SHIPPED_AUV_MODEL.parents[1]


def test_variant_names_say_their_transport():
    from imuedge.cli import _bench_variants
    from imuedge.live_bench import variant_transport

    assert _bench_variants("uav=plain+mavlink_plain+mavlink_naive_loop") == {"uav": ("plain", "mavlink_plain", "mavlink_naive_loop")}
    assert variant_transport("mavlink_recording_mcap") == ("recording_mcap", "mavlink")
    assert variant_transport("python_path") == ("python_path", "can")
    assert variant_transport("j1939_naive_loop") == ("naive_loop", "j1939")
    with pytest.raises(argparse.ArgumentTypeError, match="mavlink_plain"):
        _bench_variants("uav=mavlink_nothing")


@pytest.mark.slow
def test_the_uav_over_mavlink_compiled_python_and_naive_side_by_side(native_library):
    from imuedge.live_bench import format_bench, run_bench

    minutes = 0.3  # the preset's 5-s rest, then 13 s of live outputs
    result = run_bench(MODELS, runtime_minutes=minutes, steps=False, presets=("uav",), progress=lambda _: None,
                       variants={"uav": ("mavlink_plain", "mavlink_python_path", "mavlink_naive_loop")})
    rows = result["runtime"]
    assert list(rows) == ["uav_mavlink", "uav_mavlink_python_path", "uav_mavlink_naive_loop"]
    expected = minutes * 60 * 500
    for label, path in (("uav_mavlink", "native"), ("uav_mavlink_python_path", "python")):
        row = rows[label]
        assert row["transport"] == "mavlink" and row["sample_path"] == path, row
        assert row["samples"] >= 0.98 * expected and row["lost_samples"] == 0, row
    naive = rows["uav_mavlink_naive_loop"]
    assert naive["transport"] == "mavlink" and naive["samples"] >= 0.98 * expected, naive
    assert naive["imuedge_over_naive_cpu"] > 0
    text = format_bench(result)
    assert "runtime uav_mavlink (native sample path)" in text and "uav_mavlink_naive_loop (scripts/naive_loop.py)" in text


@pytest.mark.slow
def test_the_auv_over_j1939_compiled_and_naive_side_by_side(native_library):
    """J1939 sends neither counter nor clock: the runtime places the samples and measures the source's rate by their
    arrival, on the compiled loop."""
    from imuedge.live_bench import run_bench

    minutes = 0.5  # the preset's 20-s rest, then 10 s of live outputs
    result = run_bench(MODELS, runtime_minutes=minutes, steps=False, presets=("auv",), progress=lambda _: None,
                       variants={"auv": ("j1939_plain", "j1939_naive_loop")})
    rows = result["runtime"]
    assert list(rows) == ["auv_j1939", "auv_j1939_naive_loop"]
    expected = minutes * 60 * 100
    row = rows["auv_j1939"]
    assert row["transport"] == "slcan_j1939" and row["sample_path"] == "native", row
    assert row["samples"] >= 0.98 * expected and row["lost_samples"] == 0 and row["compiled_loop_share"] > 0.9, row
    naive = rows["auv_j1939_naive_loop"]
    assert naive["transport"] == "slcan_j1939" and naive["samples"] >= 0.98 * expected, naive
    assert naive["imuedge_over_naive_cpu"] > 0


def test_the_naive_loop_row_names_the_run_it_was_compared_with():
    """Without a plain run of its transport the naive loop is set beside the first run asked for, and says which."""
    from imuedge.live_bench import format_bench_markdown

    naive = {"loop": "scripts/naive_loop.py", "minutes_of_frames": 10, "samples": 300_000, "cpu_percent_of_one_core": 31.8}
    for row, ratio, said in ((None, None, "(imuedge run: nan× this)"), ("uav", 0.3, "(imuedge run: 0.30× this)"),
                             ("uav_recording_mcap", 0.21, "(imuedge run uav_recording_mcap: 0.21× this)")):
        text = format_bench_markdown({"runtime": {"uav_naive_loop": {**naive, "imuedge_row": row, "imuedge_over_naive_cpu": ratio}}})
        assert said in text, text
