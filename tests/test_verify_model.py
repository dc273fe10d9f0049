"""``imuedge verify``: every shipped model's golden vectors through every step file; a changed byte anywhere is
refused naming the file; outputs that drift beyond the tolerance fail naming the file and output."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imuedge.core.errors import ModelError
from imuedge.core.golden_file import GOLDEN_FILE, INPUT_KEY, output_key, read_golden
from imuedge.core.model_directory import open_model_directory
from imuedge.runtime.verify_model import verify_model

MODELS = Path(__file__).resolve().parents[1] / "models"
SHIPPED = sorted(p.parent.parent.name for p in MODELS.glob("*/onnx/manifest.json"))


def _copy(name: str, tmp_path: Path) -> Path:
    target = tmp_path / name / "onnx"
    shutil.copytree(MODELS / name / "onnx", target)
    return target


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_model_verifies_on_this_machine(name):
    report = verify_model(MODELS / name / "onnx")
    assert report["passed"], [r for r in report["files"] if not r["passed"]]
    precisions = {(r["precision"], r["chunk_frames"]) for r in report["files"]}
    assert {("float", 1), ("float", 10), ("int8", 1), ("int8", 10)} <= precisions
    for row in report["files"]:
        assert row["frames"] >= 1500 and row["call_p50_us"] <= row["call_p99_us"] < 1e6  # a timing per call, in µs
        if row["precision"] == "float":
            assert max(row["max_abs_error"].values()) <= 1e-5


def test_the_golden_frames_hold_a_rest_fast_motion_and_a_held_gap():
    imu, _, record = read_golden(open_model_directory(MODELS / "ugdn_broad" / "onnx"))
    rest = imu[:record["rest_frames"] // 2, :3]  # the rest window (the flight ramps up from its end)
    assert np.std(rest, axis=0).max() < 0.01  # still: noise about the bias (the raw gyro's, this model's input)
    assert np.abs(imu[:, :3]).max() > 5.0  # a racing quadrotor's rates
    gap = imu[record["gap_start_frame"] - 1:record["gap_start_frame"] + record["gap_frames"]]
    assert record["gap_frames"] > 1 and np.all(gap == gap[0])  # the last frame held, as the runtime fills a gap


@pytest.mark.parametrize("victim", ["golden.npz", "model.int8.onnx", "model.T10.onnx"])
def test_a_changed_byte_in_any_file_is_refused_naming_it(victim, tmp_path):
    directory = _copy("ugdn_sim_auv", tmp_path)
    path = directory / victim
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(ModelError, match=victim.replace(".", r"\.")):
        verify_model(directory)
    result = subprocess.run([sys.executable, "-m", "imuedge.cli", "verify", "--model", str(directory)],
                            capture_output=True, text=True)
    assert result.returncode == 1 and "FAILED" in result.stderr and victim in result.stderr
    assert "Traceback" not in result.stderr


def test_outputs_beyond_the_tolerance_fail_naming_file_and_output(tmp_path):
    """A reference moved by 1e-4 rad/s (re-hashed, so the files are trusted): float steps fail, int8 may not."""
    directory = _copy("ugdn_broad", tmp_path)
    model = open_model_directory(directory)
    imu, reference, _ = read_golden(model)
    moved = {output_key(o): v + np.float32(1e-4) for o, v in reference.items()}
    np.savez(directory / GOLDEN_FILE, **{INPUT_KEY: imu}, **moved)
    model.manifest.with_files({}).write(directory)  # sha256 recomputed: the check under test is the tolerance's
    report = verify_model(directory)
    assert not report["passed"]
    failed = {r["file"]: r["failed_outputs"] for r in report["files"] if not r["passed"]}
    assert failed["model.onnx"] == ["gyr_corrected_rad_s"] and "model.T10.onnx" in failed
    result = subprocess.run([sys.executable, "-m", "imuedge.cli", "verify", "--model", str(directory)],
                            capture_output=True, text=True)
    assert result.returncode == 1 and "FAILED" in result.stdout and "model.onnx" in result.stdout


def test_a_directory_without_golden_vectors_is_refused(tmp_path):
    import dataclasses

    directory = _copy("ugdn_sim_auv", tmp_path)
    model = open_model_directory(directory)
    files = {n: e for n, e in model.manifest.files.items() if n != GOLDEN_FILE}
    (directory / GOLDEN_FILE).unlink()
    dataclasses.replace(model.manifest, files=files).write(directory)
    with pytest.raises(ModelError, match="no golden vectors"):
        verify_model(directory)


def test_saved_outputs_are_every_files_outputs(tmp_path):
    report = verify_model(MODELS / "ugdn_sim_auv" / "onnx", tmp_path / "out.npz")
    with np.load(tmp_path / "out.npz") as saved:
        assert sorted(saved.files) == sorted(f"{r['file']}:gyr_corrected_rad_s" for r in report["files"])


def test_a_prefix_of_the_golden_frames_is_checked_against_the_prefix_of_the_reference():
    """What the emulated aarch64 stage runs (a step costs 50-500x there): the state starts where it starts."""
    report = verify_model(MODELS / "dpi_lstm_window_sim_uav" / "onnx", max_frames=200)
    assert report["passed"] and report["frames_checked"] == 200
    assert all(r["frames"] == 200 - 39 for r in report["files"] if r["chunk_frames"] == 1)  # after the 39 warm-up frames


def _with_pipeline_filter(tmp_path: Path, attitude_filter: str) -> Path:
    import json

    target = _copy("ugdn_broad", tmp_path)
    manifest = json.loads((target / "manifest.json").read_text())
    manifest["pipeline"]["attitude_filter"] = attitude_filter
    (target / "manifest.json").write_text(json.dumps(manifest, indent=1))
    from imuedge.core.manifest import sha256_file

    (target / "manifest.sha256").write_text(f"{sha256_file(target / 'manifest.json')}  manifest.json\n")  # an edit meant
    return target


def test_verify_names_what_runs_the_shipped_pipelines_attitude_stage():
    report = verify_model(MODELS / "ugdn_broad" / "onnx", max_frames=300)
    p = report["pipeline"]
    assert report["passed"] and p["attitude_filter"] == "vqf9d+bias_estimation" and p["problem"] is None
    assert p["runs_with"].startswith("VQF's C++ in the native library") or p["runs_with"] == "the vqf package"


def test_verify_refuses_a_pipeline_this_install_cannot_run(tmp_path, monkeypatch, capsys):
    """A pipeline whose attitude stage this runtime does not have, and a VQF pipeline on an install with neither the
    native library nor the vqf package (an aarch64 install without VQF compiled in): refused in one line, exit 1 —
    install.sh runs verify, so the install stops there, not the service at its first start."""
    from imuedge.cli import main
    from imuedge.runtime import attitude_stage_support
    from imuedge.runtime.native import library

    model = _with_pipeline_filter(tmp_path / "a", "ekf")
    report = verify_model(model, max_frames=300)
    assert not report["passed"] and "attitude filter 'ekf' is none this runtime has" in report["pipeline"]["problem"]
    assert all(r["passed"] for r in report["files"])  # the step files are fine: the pipeline is what is refused

    monkeypatch.setattr(library, "load_library", lambda: (None, "no native library here"))
    monkeypatch.setattr(attitude_stage_support.importlib.util, "find_spec", lambda name: None)
    assert main(["verify", "--model", str(MODELS / "ugdn_broad" / "onnx"), "--max-frames", "300"]) == 1
    refused = [line for line in capsys.readouterr().out.splitlines() if line.startswith("REFUSED")]
    assert refused == ["REFUSED: the shipped pipeline vqf_9d cannot run here: attitude filter vqf9d needs VQF: "
                       "neither the native library (no native library here) nor the vqf package is installed — do not "
                       "deploy this model on this machine"]
