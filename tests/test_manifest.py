"""The typed manifest: every shipped manifest parses and round-trips exactly; a hand-edited one is refused
at open, naming the field, instead of failing later in the loop."""

import copy
import json
import shutil
from pathlib import Path

import pytest

from imuedge.core.errors import ModelError
from imuedge.core.manifest import FileRole, Manifest, ModelForm, ModelKind, Precision, write_manifest_hash
from imuedge.core.model_directory import open_model_directory

REPO = Path(__file__).resolve().parents[1]
SHIPPED = sorted((REPO / "models").glob("*/onnx/manifest.json"))
UGDN_AUV = REPO / "models" / "ugdn_sim_auv" / "onnx"


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.parent.parent.name)
def test_every_shipped_manifest_parses_and_writes_back_identically(path):
    data = json.loads(path.read_text())
    manifest = Manifest.from_dict(data, str(path))
    assert manifest.to_dict() == data  # every key and value, none lost or added
    assert Manifest.from_dict(json.loads(json.dumps(manifest.to_dict())), "again") == manifest


def test_the_typed_fields_say_what_the_runtime_needs():
    manifest = open_model_directory(UGDN_AUV).manifest
    assert manifest.model_kind is ModelKind.UGDN and manifest.model_kind.corrects_gyro
    assert manifest.form is ModelForm.STREAMING and not manifest.is_dpi
    assert manifest.step_file_name(Precision.INT8, 10) == "model.T10.int8.onnx"
    assert manifest.step_chunks("float") == [1, 10]
    assert manifest.files["model.sequence.onnx"].role is FileRole.SEQUENCE
    assert set(manifest.initial_state()) == {s.input_name for s in manifest.state}
    assert manifest.input_conventions.rest_window_s == 15.0


def _edited(tmp_path, edit):
    directory = tmp_path / "model"
    shutil.copytree(UGDN_AUV, directory)
    data = json.loads((directory / "manifest.json").read_text())
    edit(data)
    (directory / "manifest.json").write_text(json.dumps(data))
    write_manifest_hash(directory)  # the edit accepted as the hash file says how: the fields are checked next
    return directory


def _set(path, value):
    def edit(data):
        node = data
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    return edit


@pytest.mark.parametrize("edit, message", [
    (_set(["receptive_field_frames"], "133"), "receptive_field_frames: expected int, got '133'"),
    (_set(["outputs", "extra_rad_s"], {"shape": [1, "T", 3], "dtype": "float32"}), "one output gyr_corrected_rad_s"),
    (_set(["outputs"], {}), "outputs is empty"),
    (_set(["model_kind"], "ugdn2"), "model_kind: 'ugdn2' is not one of the allowed values"),
    (_set(["sample_rate_hz"], -100), "sample_rate_hz: -100.0, expected a finite number > 0"),
    (_set(["input_conventions", "rest_calibration"], "yes"), "input_conventions.rest_calibration: expected bool, got 'yes'"),
    (_set(["state", 0, "shape"], [1, 6, -6]), "state\\[0\\].shape"),
    (_set(["chunk_sizes"], [1, 10, 20]), "chunk size 20 listed but no streaming_step"),
    (_set(["files", "model.onnx", "role"], "step"), "files.model.onnx.role: 'step' is not one of the allowed values"),
    (_set(["surprise"], 1), "unknown key\\(s\\) \\['surprise'\\]"),
    (_set(["schema_version"], 2), "schema_version 2"),
    (lambda d: d.pop("input_conventions"), "required key 'input_conventions' is missing"),
])
def test_a_hand_edited_manifest_is_refused_at_open_naming_the_field(tmp_path, edit, message):
    with pytest.raises(ModelError, match=message):
        open_model_directory(_edited(tmp_path, edit))


def test_a_dpi_manifest_without_its_increment_span_is_refused():
    path = REPO / "models" / "dpi_lstm_stateful_sim_uav" / "onnx" / "manifest.json"
    data = copy.deepcopy(json.loads(path.read_text()))
    del data["increment_window_frames"]
    with pytest.raises(ModelError, match="increment_window_frames"):
        Manifest.from_dict(data, "dpi")


def test_a_dpi_manifest_whose_outputs_do_not_match_its_increment_form_is_refused():
    path = REPO / "models" / "dpi_lstm_stateful_sim_uav" / "onnx" / "manifest.json"
    data = copy.deepcopy(json.loads(path.read_text()))
    assert Manifest.from_dict(copy.deepcopy(data), "dpi").is_residual  # the shipped DPI-LSTM is the residual form
    del data["increment_form"]  # read as a manifest from before residual models: absolute increments expected
    with pytest.raises(ModelError, match="an absolute DPI-LSTM model has outputs"):
        Manifest.from_dict(copy.deepcopy(data), "dpi")
    data["increment_form"] = "relative"
    with pytest.raises(ModelError, match="increment_form: 'relative' is not one of the allowed values"):
        Manifest.from_dict(data, "dpi")


def test_with_files_drops_stale_hashes_and_write_rehashes(tmp_path):
    directory = tmp_path / "model"
    shutil.copytree(UGDN_AUV, directory)
    manifest = open_model_directory(directory).manifest
    (directory / "model.sequence.onnx").write_bytes(b"changed")
    edited = manifest.with_files({})
    assert all(e.sha256 is None for e in edited.files.values())
    edited.write(directory)
    assert open_model_directory(directory).manifest.files["model.sequence.onnx"].sha256 != manifest.files["model.sequence.onnx"].sha256


def test_a_manifest_edited_after_export_is_refused_by_its_hash(tmp_path):
    directory = tmp_path / "model"
    shutil.copytree(UGDN_AUV, directory)
    text = (directory / "manifest.json").read_text()
    (directory / "manifest.json").write_text(text.replace('"warmup_frames": 0', '"warmup_frames": 5'))
    with pytest.raises(ModelError, match="the manifest was edited after export"):
        open_model_directory(directory)
    (directory / "manifest.sha256").unlink()
    with pytest.raises(ModelError, match="no manifest.sha256"):
        open_model_directory(directory)
