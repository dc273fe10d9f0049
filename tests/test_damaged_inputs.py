"""Damaged inputs a user can hand the commands: each is one `imuedge CMD: error:` line naming the file (exit 2),
never a traceback. Model directories are damaged and their hashes renewed, as a careless hand-edit would."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
UGDN_AUV = REPO / "models" / "ugdn_sim_auv" / "onnx"


def _imuedge(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "imuedge.cli", *args], capture_output=True, text=True, timeout=120,
                          cwd=REPO)


def _assert_one_error_line(result: subprocess.CompletedProcess, command: str, names: str) -> None:
    assert result.returncode == 2, (result.returncode, result.stderr[-2000:])
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    assert f"imuedge {command}: error:" in result.stderr and names in result.stderr, result.stderr[-2000:]


def _damaged(tmp_path, damage) -> Path:
    from imuedge.core.manifest import read_manifest

    directory = tmp_path / "model"
    shutil.copytree(UGDN_AUV, directory)
    damage(directory)
    read_manifest(directory / "manifest.json").write(directory)  # the hashes renewed: the damage itself must be found
    return directory


def _truncate(name: str, keep_bytes: int):
    def damage(directory: Path) -> None:
        data = (directory / name).read_bytes()
        (directory / name).write_bytes(data[:keep_bytes])
    return damage


def _copy(source: str, target: str):
    def damage(directory: Path) -> None:
        shutil.copyfile(directory / source, directory / target)
    return damage


@pytest.mark.parametrize("damage, names", [
    (_truncate("model.onnx", 2000), "model.onnx: onnxruntime cannot load it"),
    (_truncate("model.onnx", 0), "model.onnx: onnxruntime cannot load it"),
    (_copy("model.onnx", "model.T10.onnx"), "model.T10.onnx: input imu has shape [1, 1, 6], the manifest's step of T = 10"),
])
def test_a_damaged_step_file_is_one_error_in_run_and_in_verify(tmp_path, damage, names):
    directory = _damaged(tmp_path, damage)
    _assert_one_error_line(_imuedge("verify", "--model", str(directory)), "verify", names)
    run = _imuedge("run", "--config", "configs/runtime_auv_slcan.yaml", "--set", f"model={directory}",
                   "--set", "source.can.channel=/nonexistent/tty")
    _assert_one_error_line(run, "run", names)


def test_a_truncated_golden_file_is_one_error_in_verify(tmp_path):
    directory = _damaged(tmp_path, _truncate("golden.npz", 100))
    _assert_one_error_line(_imuedge("verify", "--model", str(directory)), "verify", "golden.npz: not a golden-vector file")


def test_a_manifest_hash_file_that_is_not_text_is_one_error(tmp_path):
    directory = tmp_path / "model"
    shutil.copytree(UGDN_AUV, directory)
    (directory / "manifest.sha256").write_bytes(b"\xff\xfe\x00garbage")
    _assert_one_error_line(_imuedge("verify", "--model", str(directory)), "verify", "does not match manifest.sha256")


def test_a_known_os_condition_during_a_run_is_one_log_line_and_a_bug_keeps_its_traceback(caplog):
    import errno
    import logging

    from imuedge.runtime.health import Health

    health = Health()
    with caplog.at_level(logging.WARNING, logger="imuedge.runtime"):
        health.contained("log_error", OSError(errno.ENOSPC, "No space left on device", "/logs/run.blf"))
        health.contained("decode_error", KeyError("x"))
    full, bug = caplog.records
    assert full.exc_info is None and "No space left on device (/logs/run.blf) — that log stops" in full.getMessage()
    assert bug.exc_info is not None  # an unknown failure: its traceback is what a bug report needs
    assert health.counts["log_error"] == 1 and health.counts["decode_error"] == 1
