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
    """One line naming the defect: ``verify`` FAILED (exit 1, its check failed), anything else an error (exit 2)."""
    code, words = (1, "imuedge verify: FAILED:") if command == "verify" else (2, f"imuedge {command}: error:")
    assert result.returncode == code, (result.returncode, result.stderr[-2000:])
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    assert words in result.stderr and names in result.stderr, result.stderr[-2000:]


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


def _run_on(directory: Path) -> subprocess.CompletedProcess:
    return _imuedge("run", "--config", "configs/runtime_auv_slcan.yaml", "--set", f"model={directory}",
                    "--set", "source.can.channel=/nonexistent/tty")


def test_a_truncated_golden_file_is_one_error_in_verify_and_in_run(tmp_path):
    directory = _damaged(tmp_path, _truncate("golden.npz", 100))
    _assert_one_error_line(_imuedge("verify", "--model", str(directory)), "verify", "golden.npz: not a golden-vector file")
    _assert_one_error_line(_run_on(directory), "run", "golden.npz: not a golden-vector file")


def _reweighted(name: str, scale: float):
    """Every float weight of ``name`` scaled: a valid graph of the right shapes, but not the model trained."""
    def damage(directory: Path) -> None:
        import onnx
        from onnx import numpy_helper

        model = onnx.load(directory / name)
        for tensor in model.graph.initializer:
            values = numpy_helper.to_array(tensor)
            if values.dtype.kind == "f" and values.size > 8:
                tensor.CopyFrom(numpy_helper.from_array(values * scale, tensor.name))
        onnx.save(model, directory / name)
    return damage


@pytest.mark.parametrize("name", ["model.onnx", "model.T10.onnx"])
def test_a_valid_model_that_is_not_the_trained_one_is_refused_by_run_at_start(tmp_path, name):
    """Other weights under renewed hashes: each step file the run would use streams the first golden frames at
    start, and one that does not compute PyTorch's outputs is refused naming it — before a frame is read."""
    pytest.importorskip("onnx")
    directory = _damaged(tmp_path, _reweighted(name, 1.02))
    _assert_one_error_line(_run_on(directory), "run", f"{name}: does not compute its golden vectors")
    assert "FAILED" in _imuedge("verify", "--model", str(directory)).stdout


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


def _bad_inputs(tmp_path: Path) -> list[tuple[str, list[str]]]:
    """(what, the command's arguments): each must be one error line."""
    config = REPO / "configs" / "runtime_auv_slcan.yaml"
    latin1 = tmp_path / "latin1.yaml"
    latin1.write_bytes(config.read_bytes() + "# caf\xe9\n".encode("latin-1"))
    csv = tmp_path / "flight.csv"
    csv.write_text("t,gx,gy,gz,ax,ay,az\n0,0,0,0,0,0,9.8\n0.01,0,0,0,0,0,9.8\n0.02,0,0,0,0,0,9.8\n")
    (tmp_path / "flight.columns.yaml").write_text("time: {column: t, unit: s}\ngyr: {columns: [gx, gy, gz], unit: rad/s}\n"
                                                 "acc: {columns: [ax, ay, az], unit: m/s^2}\nframes: [FRD, NED]\n")
    magic = tmp_path / "magic.mcap"
    magic.write_bytes(b"\x89MCAP0\r\n")
    (tmp_path / "a_directory.blf").mkdir()
    return [
        ("a config that is not UTF-8", ["run", "--config", str(latin1)]),
        ("CAN options that are a list", ["run", "--config", str(config), "--set", "source.can.options=[1, 2]"]),
        ("a deadline of 1e300 s", ["run", "--config", str(config), "--set", "estimator.deadline_s=1e300"]),
        ("a --set value that is not YAML", ["run", "--config", str(config), "--set", "stop.idle_exit_s=[1"]),
        ("a CAN log path that is a directory", ["run", "--config", str(config), "--set",
                                                f"log.can_log={tmp_path / 'a_directory.blf'}"]),
        ("a CAN log of a format python-can cannot write", ["run", "--config", str(config), "--set",
                                                           f"log.can_log={tmp_path / 'frames.xyz'}"]),
        ("a column map whose frames are a list", ["convert", str(csv), "--out", str(tmp_path / "x.imurec.npz")]),
        ("a file that is only the MCAP magic", ["convert", str(magic), "--out", str(tmp_path / "y.imurec.npz")]),
        ("convert to a directory that cannot be made", ["convert", str(REPO / "configs"), "--out", "/proc/x.imurec.npz"]),
    ]


def test_every_enumerated_bad_input_is_one_error_line_never_a_traceback(tmp_path):
    failures = []
    for what, args in _bad_inputs(tmp_path):
        result = _imuedge(*args)
        if result.returncode != 2 or "Traceback" in result.stderr or f"imuedge {args[0]}: error:" not in result.stderr:
            failures.append(f"{what}: exit {result.returncode}: {result.stderr.strip()[-400:]}")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("edit, names", [
    (lambda m: m["input_conventions"].update(rest_window_s=1e9), "rest_window_s: 1000000000.0, expected ≤ 600"),
    (lambda m: m.update(sample_rate_hz=1e7), "sample_rate_hz: 10000000.0, expected ≤ 10000"),
    (lambda m: m["state"][0].update(shape=[1, 100000, 100000]), "shape's numbers"),
])
def test_a_manifest_value_that_sizes_memory_is_bounded_in_run_and_verify(tmp_path, edit, names):
    """Hand-edited with its hash renewed: one error line, never an allocation of terabytes."""
    import json

    from imuedge.core.manifest import write_manifest_hash

    directory = tmp_path / "model"
    shutil.copytree(UGDN_AUV, directory)
    manifest = json.loads((directory / "manifest.json").read_text())
    edit(manifest)
    (directory / "manifest.json").write_text(json.dumps(manifest))
    write_manifest_hash(directory)
    _assert_one_error_line(_imuedge("verify", "--model", str(directory)), "verify", names)
    _assert_one_error_line(_run_on(directory), "run", names)


def test_a_config_with_a_key_that_is_no_name_is_one_error_line(tmp_path):
    config = tmp_path / "runtime.yaml"
    config.write_text("model: models/ugdn_sim_auv/onnx\n? [a, b]\n: 1\n")
    _assert_one_error_line(_imuedge("run", "--config", str(config)), "run", "line 2: a key must be a name")
