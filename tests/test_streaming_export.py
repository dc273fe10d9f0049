"""The exported streaming step, run frame by frame and chunk by chunk through onnxruntime with the
state carried, gives what the PyTorch model gives offline over the whole sequence."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

from imuedge.export.streaming_onnx import gyro_graph, write_onnx  # noqa: E402
from imuedge.train.models import build_model  # noqa: E402


def _model_with_trained_looking_weights(kind):
    model = build_model(kind, {})
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(0.2 * torch.randn(p.shape, generator=g))
        for block in model.blocks:  # realistic BatchNorm statistics, so folding is exercised
            if isinstance(block.norm, torch.nn.BatchNorm1d):
                block.norm.running_mean.normal_(0, 0.5, generator=g)
                block.norm.running_var.uniform_(0.5, 2.0, generator=g)
        model.set_normalization(torch.tensor([0.0, 0, 0, 0, 0, 9.8]), torch.tensor([0.5, 0.5, 0.5, 1, 1, 1]))
    return model.eval()


def _imu(frames):
    rng = np.random.default_rng(5)
    return np.concatenate([0.5 * rng.normal(size=(frames, 3)), [0, 0, 9.8] + rng.normal(size=(frames, 3))], axis=1)


def _stream(path, imu, chunk, state_shapes):
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    state = {f"{n}_in": np.zeros(s, np.float32) for n, s in state_shapes.items()}
    out = []
    for start in range(0, len(imu), chunk):
        result = session.run(None, {"imu": imu[None, start:start + chunk].astype(np.float32), **state})
        out.append(result[0][0])
        state = {f"{n}_in": v for n, v in zip(state_shapes, result[1:])}
    return np.concatenate(out)


@pytest.mark.parametrize("kind", ["ugdn", "gyros_net"])
def test_batchnorm_is_folded_into_each_conv(kind):
    """No normalisation node of its own: each block is one Conv (the streaming test below checks the numbers)."""
    model = _model_with_trained_looking_weights(kind)
    ops = [n.op_type for n in gyro_graph(model, "step").build(1).graph.node]
    assert ops.count("Conv") == len(model.blocks) and "BatchNormalization" not in ops


@pytest.mark.parametrize("kind", ["ugdn", "gyros_net"])
@pytest.mark.parametrize("chunk", [1, 10])
def test_onnx_streaming_matches_pytorch_offline(kind, chunk, tmp_path):
    model = _model_with_trained_looking_weights(kind)
    io = write_onnx(gyro_graph(model, "step"), tmp_path / "step.onnx", chunk)
    imu = _imu(2000)
    with torch.no_grad():
        offline = model(torch.from_numpy(imu).float().unsqueeze(0))[0].numpy()
    streamed = _stream(tmp_path / "step.onnx", imu, chunk, io["state_shapes"])
    assert np.max(np.abs(streamed - offline)) <= 1e-5


def test_export_command_writes_checked_onnx_and_a_manifest_with_hashes(miscalibrated_gyro_dir, tmp_path):
    import json

    import onnx

    from imuedge.cli import main
    from imuedge.core.manifest import sha256_file
    from imuedge.train.config_schema import DataConfig, GyroModelConfig, GyroTrainConfig, OptimConfig
    from imuedge.train.gyro.training import train_gyro

    train_gyro(GyroTrainConfig(task="gyro", name="t", data=DataConfig(path=str(miscalibrated_gyro_dir)),
                               model=GyroModelConfig(kind="ugdn"), out=str(tmp_path / "m"),
                               optim=OptimConfig(steps=2, batch_sequences=2, sequence_frames=1024)), progress=False)
    assert main(["export", "--model", str(tmp_path / "m"), "--out", str(tmp_path / "dir"), "--chunks", "1", "10",
                 "--allow-worse"]) == 0  # 2 training steps: the gate is tested on its own
    manifest = json.loads((tmp_path / "dir" / "manifest.json").read_text())
    assert manifest["schema_version"] == 1 and manifest["model_kind"] == "ugdn"
    # measured from the converted graph: the LSTM carries state, so an output reaches back without bound
    assert manifest["chunk_sizes"] == [1, 10] and manifest["receptive_field_frames"] is None
    assert [(s["name"], s["shape"]) for s in manifest["state"]] == [  # named by each layer's path in the model
        ("blocks_0_buffer", [1, 6, 6]), ("blocks_1_buffer", [1, 16, 24]), ("blocks_2_buffer", [1, 64, 96]),
        ("blocks_3_buffer", [1, 128, 6]), ("lstm_l0_h", [1, 1, 3]), ("lstm_l0_c", [1, 1, 3]), ("lstm_l1_h", [1, 1, 3]),
        ("lstm_l1_c", [1, 1, 3])]
    assert [n for n, e in manifest["files"].items() if e["role"] == "golden_vectors"] == ["golden.npz"]
    for name, entry in manifest["files"].items():
        assert entry["sha256"] == sha256_file(tmp_path / "dir" / name)
        if entry["role"] != "golden_vectors":
            onnx.checker.check_model(str(tmp_path / "dir" / name), full_check=True)
    card = (tmp_path / "dir" / "README.md").read_text()  # the model card, from the manifest just written
    assert "**Ships** UGDN gyro denoiser" in card and "gyro, accelerometer at 100 Hz" in card


def _exported_dir(tmp_path):
    from imuedge.export.export_model_dir import export_model_dir
    from imuedge.train.checkpoint import save_model_dir

    model = _model_with_trained_looking_weights("ugdn")
    save_model_dir(tmp_path / "m", model, {}, {"config": {"data": {}}, "split": {},
                   "inputs": {"rate_hz": 100.0, "rest_calibration": True, "receptive_field_frames": 133},
                   "metrics": {"test": {}}})
    export_model_dir(tmp_path / "m", tmp_path / "dir", (1,), allow_worse=True)  # untrained: no metrics to judge
    return tmp_path / "dir"


def test_runtime_loader_refuses_a_file_whose_sha256_no_longer_matches(tmp_path):
    from imuedge.core.errors import ModelError
    from imuedge.core.model_directory import open_model_directory
    from imuedge.core.onnx_session import open_session

    directory = _exported_dir(tmp_path)
    opened = open_model_directory(directory, expected_rate_hz=100.0)
    out = open_session(opened.step_file(1)).run(None, {"imu": np.zeros((1, 1, 6), np.float32), **opened.initial_state()})
    assert out[0].shape == (1, 1, 3)
    with open(directory / "model.onnx", "r+b") as f:  # flip one byte
        f.seek(100)
        byte = f.read(1)
        f.seek(100)
        f.write(bytes([byte[0] ^ 0xFF]))
    with pytest.raises(ModelError, match="sha256 .* does not match the manifest"):
        open_model_directory(directory)


def test_runtime_loader_refuses_a_model_for_another_rate(tmp_path):
    from imuedge.core.errors import ModelError
    from imuedge.core.model_directory import open_model_directory

    with pytest.raises(ModelError, match="runs at 100.0 Hz"):
        open_model_directory(_exported_dir(tmp_path), expected_rate_hz=500.0)


def test_quantize_adds_the_measured_int8_step_that_the_loader_accepts_with_parity_figures(miscalibrated_gyro_dir, tmp_path):
    """Every set of the graph's quantizable node kinds is measured; the int8 file holds the chosen set (its ops
    are in the graph, state tensors stay float), the manifest records every candidate and the default precision."""
    import onnx

    from imuedge.core.model_directory import open_model_directory
    from imuedge.export.int8_selection import METRIC_TOLERANCE
    from imuedge.export.quantize import quantize_model_dir

    directory = _exported_dir(tmp_path)
    entry = quantize_model_dir(directory, miscalibrated_gyro_dir, miscalibrated_gyro_dir, 3000, 3000)["model.int8.onnx"]
    graph = onnx.load(str(directory / "model.int8.onnx")).graph
    ops = {n.op_type for n in graph.node}
    if entry.static_qdq_ops:
        assert {"QuantizeLinear", "DequantizeLinear"} <= ops
    if "LSTM" in entry.dynamic_ops:
        assert "DynamicQuantizeLSTM" in ops and "LSTM" not in ops
    quantized_inputs = {i for n in graph.node if n.op_type in ("QuantizeLinear", "DynamicQuantizeLinear") for i in n.input}
    assert not any(i.endswith("_in") for i in quantized_inputs)  # state tensors stay float
    assert entry.parity_vs_float["frames"] == 3000
    # int8 noise, far below a gyro's rate (which set is chosen depends on this machine's timing: a quantized
    # calibration MatMul, where it keeps the metric, reaches a few 1e-2 rad/s)
    assert entry.parity_vs_float["outputs"]["gyr_corrected_rad_s"]["max_abs"] < 0.1
    opened = open_model_directory(directory)  # hashes rewritten for every file
    assert "model.int8.onnx" in opened.manifest.files
    choice = opened.manifest.precision_choice
    kinds = {"Conv", "MatMul", "LSTM"}  # UGDN's quantizable kinds: every subset, the empty one (the float graph) too
    assert len(choice.candidates) == 2 ** len(kinds)
    (chosen,) = [row for row in choice.candidates if row["chosen"]]
    assert (tuple(chosen["static_qdq_ops"]), tuple(chosen["dynamic_ops"])) == (entry.static_qdq_ops, entry.dynamic_ops)
    assert all(row["step_us"] > 0 and np.isfinite(row["aoe_deg"]) for row in choice.candidates)
    assert (choice.default.value == "int8") == (chosen["qualifies"] and chosen["ratio_vs_float"] <= 1.0)
    assert abs(chosen["relative_change"]) <= METRIC_TOLERANCE or not (entry.static_qdq_ops or entry.dynamic_ops)
    assert opened.manifest.resolve_precision("auto") is choice.default


def test_split_run_state_handed_to_a_fresh_session_gives_the_same_outputs(tmp_path):
    from imuedge.core.model_directory import open_model_directory
    from imuedge.core.onnx_session import open_session

    opened = open_model_directory(_exported_dir(tmp_path))
    imu = _imu(400).astype(np.float32)

    def run(session, frames, state):
        names, outs = list(state), []
        for k in range(len(frames)):
            res = session.run(None, {"imu": frames[None, k:k + 1], **state})
            outs.append(res[0][0, 0])
            state = dict(zip(names, res[1:]))
        return np.array(outs), state

    whole, _ = run(open_session(opened.step_file(1)), imu, opened.initial_state())
    first, handed = run(open_session(opened.step_file(1)), imu[:200], opened.initial_state())
    second, _ = run(open_session(opened.step_file(1)), imu[200:], {k: v.copy() for k, v in handed.items()})
    np.testing.assert_array_equal(np.concatenate([first, second]), whole)
