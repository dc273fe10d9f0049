"""Choosing the int8 node set by measurement: the rules on given measurements, and onnxruntime's pre-processing
on a shipped step graph (which its symbolic shape inference refused as cyclic while an LSTM's Y was unnamed)."""

from pathlib import Path

import numpy as np
import pytest

from imuedge.export.int8_selection import Candidate, choose

REPO = Path(__file__).resolve().parents[1]


def _candidates(rows):
    return [Candidate(static, dynamic, Path("unused"), step_us=us, metric=metric, size_bytes=size)
            for static, dynamic, us, metric, size in rows]


FLOAT_US, FLOAT_METRIC = 40.0, 1.0


def test_a_faster_set_that_keeps_the_metric_becomes_the_int8_file_and_the_default():
    rows = [((), (), 40.0, 1.0, 900), ((), ("MatMul",), 30.0, 1.20, 800), ((), ("LSTM",), 32.0, 1.01, 300),
            ((), ("MatMul", "LSTM"), 35.0, 1.02, 250)]
    chosen, choice = choose(FLOAT_US, FLOAT_METRIC, "position_rmse_m", _candidates(rows))
    assert chosen.dynamic_ops == ("LSTM",)  # the fastest of those within 5 %: MatMul alone is faster, but 20 % worse
    assert choice.default.value == "int8" and "faster than float" in choice.reason
    assert [r["chosen"] for r in choice.candidates] == [False, False, True, False]


def test_sets_within_five_percent_of_the_fastest_are_a_tie_won_by_the_metric():
    rows = [((), (), 40.0, 1.0, 900), ((), ("LSTM",), 27.8, 1.0087, 283), ((), ("MatMul", "LSTM"), 28.3, 1.0075, 232),
            (("Conv",), ("LSTM",), 30.0, 1.0, 200)]
    chosen, _ = choose(FLOAT_US, FLOAT_METRIC, "position_rmse_m", _candidates(rows))
    assert chosen.dynamic_ops == ("MatMul", "LSTM") and not chosen.static_ops  # 30.0 µs is beyond the 5 % tie


def test_where_no_set_is_faster_float_is_the_default_and_int8_the_smallest_that_keeps_the_metric():
    rows = [((), (), 40.0, 1.0, 900), (("Conv",), (), 55.0, 1.0, 80), ((), ("LSTM",), 42.0, 1.0, 850),
            (("Conv",), ("MatMul",), 56.0, 3.0, 70)]
    chosen, choice = choose(FLOAT_US, FLOAT_METRIC, "aoe_deg", _candidates(rows))
    assert chosen.static_ops == ("Conv",) and not chosen.dynamic_ops  # 80 kB; the 70-kB set moves the AOE 3x
    assert choice.default.value == "float" and "no int8 node set is faster" in choice.reason and "1.38x" in choice.reason


def test_a_set_that_keeps_the_metric_but_makes_a_bigger_file_than_float_is_not_the_int8_file():
    """Nine calibration weights: dynamic quantization adds its scales and casts, 4x the float file, and is slower."""
    rows = [((), (), 4.0, 1.0, 1000), ((), ("MatMul",), 4.6, 0.96, 4400)]
    chosen, choice = choose(4.0, FLOAT_METRIC, "aoe_deg", _candidates(rows))
    assert not (chosen.static_ops or chosen.dynamic_ops)
    assert choice.default.value == "float" and "the int8 file is the float graph" in choice.reason


def test_where_every_set_moves_the_metric_nothing_is_quantized_and_that_is_said():
    rows = [((), (), 40.5, 1.0, 900), ((), ("MatMul",), 38.0, 4.0, 300)]
    chosen, choice = choose(FLOAT_US, FLOAT_METRIC, "aoe_deg", _candidates(rows))
    assert not (chosen.static_ops or chosen.dynamic_ops)
    assert choice.default.value == "float" and "the int8 file is the float graph" in choice.reason


def test_onnxruntimes_preprocessing_runs_on_the_shipped_step_and_computes_the_same(tmp_path):
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    from imuedge.core.model_directory import open_model_directory
    from imuedge.core.onnx_session import open_session
    from imuedge.core.stateful_step import stream_through
    from imuedge.export.int8_selection import candidate_op_sets, preprocessed

    directory = open_model_directory(REPO / "models" / "ugdn_sim_auv" / "onnx")
    pre = preprocessed(directory.step_file(1), tmp_path)
    imu = np.random.default_rng(2).normal(0.0, 0.3, (300, 6)).astype(np.float32)
    float_out = stream_through(open_session(directory.step_file(1)), directory.manifest, imu, 1).outputs
    pre_out = stream_through(open_session(pre), directory.manifest, imu, 1).outputs
    np.testing.assert_allclose(pre_out["gyr_corrected_rad_s"], float_out["gyr_corrected_rad_s"], atol=1e-6)
    sets = candidate_op_sets(directory.step_file(1))
    assert sets[0] == ((), ()) and (("Conv",), ("MatMul", "LSTM")) in sets and len(sets) == 8
