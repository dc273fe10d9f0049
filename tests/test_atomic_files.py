"""Model directories, checkpoints and reports are written whole or not at all: a failure half-way (here an
exception injected after some files are written) leaves the previous directory exactly as it was, still
opening; a successful write replaces it and leaves no temporary files behind."""

import shutil

import pytest

from imuedge.core.atomic_files import replacing_directory, write_text_atomic


def _tree(path):
    return {p.relative_to(path).as_posix(): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def test_a_failed_directory_write_leaves_the_previous_one(tmp_path):
    target = tmp_path / "model"
    target.mkdir()
    (target / "a.onnx").write_bytes(b"old a")
    (target / "manifest.json").write_text("{}")
    before = _tree(target)
    with pytest.raises(RuntimeError):
        with replacing_directory(target, keep_existing_files=True) as staging:
            (staging / "a.onnx").unlink()
            (staging / "a.onnx").write_bytes(b"new a")
            (staging / "b.int8.onnx").write_bytes(b"half")
            raise RuntimeError("quantization failed half-way")
    assert _tree(target) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]  # no staging left behind


def test_a_successful_directory_write_replaces_it_whole(tmp_path):
    target = tmp_path / "model"
    target.mkdir()
    (target / "stale.onnx").write_bytes(b"x")
    with replacing_directory(target) as staging:
        (staging / "model.onnx").write_bytes(b"new")
    assert _tree(target) == {"model.onnx": b"new"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]


def test_write_text_atomic_leaves_no_partial_file(tmp_path):
    path = write_text_atomic(tmp_path / "r.json", "one")
    assert path.read_text() == "one"
    write_text_atomic(path, "two")
    assert path.read_text() == "two" and [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_a_quantize_that_fails_half_way_leaves_a_directory_that_still_opens(tmp_path, monkeypatch):
    pytest.importorskip("onnxruntime")
    from imuedge.core.model_directory import open_model_directory
    from imuedge.export import quantize

    source = shutil.copytree(__import__("pathlib").Path(__file__).resolve().parents[1] / "models" / "ugdn_sim_auv" / "onnx",
                             tmp_path / "onnx")
    before = _tree(source)

    def fail_after_first(source, target, feeds, static_ops, dynamic_ops):
        target.write_bytes(b"not a model")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(quantize, "quantize_step", fail_after_first)
    monkeypatch.setattr(quantize, "model_inputs", lambda *a, **k: [])
    monkeypatch.setattr(quantize, "prepared_recordings", lambda *a, **k: [])
    with pytest.raises(OSError):
        quantize.quantize_model_dir(source, "unused", "unused")
    assert _tree(source) == before
    open_model_directory(source)  # hashes and manifest as they were


def test_written_files_and_directories_get_ordinary_permissions(tmp_path):
    import os
    import stat

    mask = os.umask(0o022)
    try:
        path = write_text_atomic(tmp_path / "m.json", "{}")
        with replacing_directory(tmp_path / "d") as staging:
            (staging / "f").write_text("x")
    finally:
        os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "d").stat().st_mode) == 0o755


def test_an_interrupted_recording_write_leaves_the_old_file_or_none(tmp_path, monkeypatch):
    """`convert`, `recover --out` and the runtime's clean exit all write through write_recording: a disk that fills
    half-way (the fsync fails) leaves the previous file byte for byte, or no file, and one DataError naming it."""
    import os

    import numpy as np

    from imuedge.core.errors import DataError
    from imuedge.core.recording import Recording
    from imuedge.core.recording_file import read_recording, write_recording

    def recording(n: int) -> Recording:
        t = np.arange(n) / 100.0
        return Recording(name="r", source="test", rate_hz=100.0, t_s=t, gyr_rad_s=np.zeros((n, 3)),
                         acc_m_s2=np.tile([0.0, 0.0, 9.81], (n, 1)))

    old = write_recording(recording(100), tmp_path / "kept.imurec.npz")
    before = old.read_bytes()

    def disk_full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", disk_full)
    with pytest.raises(DataError, match="kept.imurec.npz: cannot write the recording \\(No space left on device\\)"):
        write_recording(recording(5000), old)
    with pytest.raises(DataError, match="new.imurec.npz: cannot write"):
        write_recording(recording(5000), tmp_path / "new.imurec.npz")
    monkeypatch.undo()
    assert old.read_bytes() == before and read_recording(old).n_samples == 100
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.imurec.npz"]  # no partial file, no temporary left
