"""The compiled estimator steps for a live sample (runtime/native/estimator_lane.c) against the Python steps they
replace: the same samples into three estimators — the pure-Python one (no library: Python's IOBinding, the
Python attitude stages), the compiled library's with its lane switched off, and with it on — must give the same
outputs, bit for bit, and the same health; for UGDN with the DVL and DPI-LSTM with its windows, the open-loop
and Mahony attitude stages, on clean samples, with every step late (fallback) and with a step that fails."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from runtime_harness import SHIPPED_AUV_MODEL, auv_recording  # noqa: E402

DPI_MODEL = SHIPPED_AUV_MODEL.parents[1] / "dpi_lstm_stateful_sim_uav" / "onnx"


@pytest.fixture(scope="module")
def lib(native_library):
    from imuedge.runtime.native.library import load_library

    return load_library()[0]


def _uav_recording(seconds: float, seed: int):
    from imuedge.firmware_sim.generate import simulate_sequence
    from imuedge.firmware_sim.imu_error_model import draw_unit
    from imuedge.firmware_sim.scenarios import scenario

    sc = scenario("uav")
    a, c = np.random.SeedSequence(seed).spawn(2)
    return simulate_sequence(sc, seconds / 60.0, c, draw_unit(sc.imu(), np.random.default_rng(a)), None, f"uav_{seed}")


def _estimator(model, library, lane: bool, attitude: str, deadline_s: float):
    from imuedge.core.model_directory import open_model_directory
    from imuedge.runtime.estimator import Estimator
    from imuedge.runtime.health import Health
    from imuedge.runtime.runtime_config import EstimatorConfig

    cfg = EstimatorConfig(deadline_s=max(deadline_s, 1e-4))
    cfg.attitude.filter = attitude
    est = Estimator(open_model_directory(model), cfg, Health(), native_library=library)
    est._deadline_ns = int(deadline_s * 1e9)  # below what a config may set: every step late
    assert (est._lane is not None) == (library is not None), est._lane  # every case here is one the lane covers
    if not lane:
        est._lane = None
    return est


def _run(est, recording, break_step_at: int | None = None):
    """Every output row (sample index, values, position known, fallback) and the health, for ``recording``'s
    samples (its DVL every 10th) fed one at a time, as the loop feeds them."""
    from imuedge.runtime.imu_decoders import DvlMeasurement, ImuSample

    sample, dvl = ImuSample(), DvlMeasurement()
    rows = []
    dvl_vel = recording.extras.get("dvl_vel_body_m_s")
    for k in range(recording.n_samples):
        if break_step_at is not None and k == break_step_at:
            _break(est)
        sample.gyr_rad_s[:], sample.acc_m_s2[:] = recording.gyr_rad_s[k], recording.acc_m_s2[k]
        sample.mag_uT[:] = np.nan
        if dvl_vel is not None and k % 10 == 0:
            dvl.vel_body_m_s[:], dvl.valid = dvl_vel[k], True
            est.on_dvl(dvl)
        for out in est.on_sample(sample):
            rows.append((out.sample_index, out.values.copy(), out.position_known, out.fallback, out.catching_up))
    return rows, dict(est.health.counts)


def _break(est) -> None:
    """From here every T = 1 step fails in onnxruntime (its input bound with the wrong shape); the Python step
    raises, the compiled one returns the failure: both fall back the same way."""
    step = est.stepper._single
    wrong = np.zeros((1, 2, 6), np.float32)
    step._wrong_frames = wrong
    if hasattr(step, "_bind_tensor"):
        for binding in (0, 1):
            step._bind_tensor(binding, 0, 0, "imu", wrong)
    else:
        for binding in step._bindings:
            binding.bind_cpu_input("imu", wrong)


def _assert_same(reference, other) -> None:
    (rows_ref, health_ref), (rows, health) = reference, other
    assert len(rows_ref) == len(rows) > 1000
    for k, (a, b) in enumerate(zip(rows_ref, rows)):
        assert a[0] == b[0] and a[2:] == b[2:], (k, a, b)
        np.testing.assert_array_equal(a[1], b[1], err_msg=f"row {k}")
    assert health_ref == health


CASES = [("ugdn_dvl", SHIPPED_AUV_MODEL, "integrate"), ("ugdn_dvl", SHIPPED_AUV_MODEL, "mahony"),
         ("ugdn_dvl", SHIPPED_AUV_MODEL, "vqf"), ("dpi_lstm", DPI_MODEL, "integrate"), ("dpi_lstm", DPI_MODEL, "mahony")]


@pytest.mark.parametrize("name,model,attitude", CASES, ids=[f"{c[0]}-{c[2]}" for c in CASES])
def test_the_lane_gives_the_python_steps_values(lib, name, model, attitude):
    recording = auv_recording(40.0, seed=5) if model == SHIPPED_AUV_MODEL else _uav_recording(10.0, seed=5)
    # VQF's reference without the library is the vqf package (another build of the same C++): the library's VQF
    # with the lane off is the reference of the lane there
    references = ((lib, False),) if attitude == "vqf" else ((None, False), (lib, False))
    runs = [_run(_estimator(model, library, lane, attitude, 5.0), recording) for library, lane in (*references, (lib, True))]
    runs = runs if len(runs) == 3 else [runs[0], *runs]
    _assert_same(runs[0], runs[1])
    _assert_same(runs[0], runs[2])
    assert runs[2][1]["fallback_steps"] == 0 and any(r[2] for r in runs[2][0])  # a position, and the model's rates


@pytest.mark.parametrize("model", [SHIPPED_AUV_MODEL, DPI_MODEL], ids=["ugdn_dvl", "dpi_lstm"])
def test_late_and_failing_steps_fall_back_as_the_python_steps_do(lib, model):
    recording = auv_recording(40.0, seed=6) if model == SHIPPED_AUV_MODEL else _uav_recording(10.0, seed=6)
    late = [_run(_estimator(model, lib, lane, "integrate", 1e-9), recording) for lane in (False, True)]
    _assert_same(*late)
    assert late[1][1]["deadline_miss"] == late[1][1]["fallback_steps"] > 1000
    broken_at = recording.n_samples // 2
    failing = [_run(_estimator(model, library, lane, "integrate", 5.0), recording, broken_at)
               for library, lane in ((None, False), (lib, False), (lib, True))]
    _assert_same(failing[0], failing[1])
    _assert_same(failing[0], failing[2])
    health = failing[2][1]
    assert health["step_failed"] > 100 and health["state_reset"] >= health["step_failed"] // 10, health


def test_mahony_in_c_is_the_python_filter_bit_for_bit(lib):
    from imuedge.core.mahony_filter import MahonyFilter, MahonyParams
    from imuedge.runtime.native.strapdown import NativeMahonyAttitude, Quaternion

    rng = np.random.default_rng(9)
    reference = MahonyFilter([1.0, 0.0, 0.0, 0.0], MahonyParams(1.5, 0.02))
    native, q = NativeMahonyAttitude(lib, 1.5, 0.02), Quaternion(1.0, 0.0, 0.0, 0.0)
    for k in range(5000):
        g = rng.normal(0.0, 1.0, 3).tolist()
        a = [0.0, 0.0, 0.0] if k % 97 == 0 else rng.normal([0.0, 0.0, 9.8], 2.0).tolist()  # no specific force
        expected = reference.update(*g, *a, 0.002)
        native.advance(q, *g, *a, 0.002)
        assert list(q) == expected, k
    assert list(native.integral_rad_s) == reference.integral_rad_s
