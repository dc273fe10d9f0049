"""DPI-LSTM's exported graphs (stateful and window) and ``imuedge parity`` on models trained here for a few steps:
float ONNX streaming (T = 1 and chunked) and the full-sequence model within 1e-5 of PyTorch offline over
≥ 20,000 frames; int8 within 5 % of the float downstream metric; int8 ≤ 35 % of float above 100k parameters."""

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from imuedge.cli import main  # noqa: E402
from imuedge.export.dpi_onnx import dpi_graph  # noqa: E402
from imuedge.export.streaming_onnx import write_onnx  # noqa: E402
from imuedge.train.models.dpi_lstm import DpiLstm  # noqa: E402

FLOAT_TOLERANCE = 1e-5


def _random_dpi(form):
    torch.manual_seed(4)
    model = DpiLstm(window_frames=40, hidden=32, branch_hidden=16, stateful=form == "stateful")
    model.set_normalization(torch.tensor([0.0, 0, 0, 0, 0, 9.8]), torch.tensor([1.0, 1, 1, 3, 3, 3]),
                            torch.zeros(6), torch.tensor([0.01, 0.01, 0.01, 0.1, 0.1, 0.1]))
    return model.eval()


def _imu(frames):
    rng = np.random.default_rng(2)
    return np.concatenate([rng.normal(size=(frames, 3)), [0, 0, 9.8] + 2 * rng.normal(size=(frames, 3))], 1).astype(np.float32)


def _stream(path, imu, chunk, state):
    import onnxruntime as ort

    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    state = {f"{n}_in": v.numpy() for n, v in state.items()}
    names = list(state)
    outs = []
    for start in range(0, len(imu), chunk):
        result = session.run(None, {"imu": imu[None, start:start + chunk], **state})
        outs.append(np.concatenate([r[0] for r in result[:3]], axis=1))
        state = dict(zip(names, result[3:]))
    return np.concatenate(outs)


@torch.no_grad()
def _offline(model, imu, form):
    x = torch.from_numpy(imu).unsqueeze(0)
    if form == "stateful":
        translation, quat, _, _ = model.forward_sequence(x)
        return torch.cat([translation[0], quat[0]], 1).numpy()
    w = model.window_frames
    windows = x[0].unfold(0, w, 1).transpose(1, 2)  # PyTorch's own unfold: independent of the export's gather
    translation, quat, _ = model.forward_window(windows)
    return np.concatenate([np.full((w - 1, 10), np.nan, np.float32), torch.cat([translation, quat], 1).numpy()])


@pytest.mark.parametrize("form", ["stateful", "window"])
@pytest.mark.parametrize("chunk", [1, 10])
def test_dpi_streaming_step_matches_pytorch_offline(form, chunk, tmp_path):
    model = _random_dpi(form)
    graph = dpi_graph(model, form, "step")
    write_onnx(graph, tmp_path / "step.onnx", chunk)
    imu = _imu(600)
    streamed, offline = _stream(tmp_path / "step.onnx", imu, chunk, graph.state), _offline(model, imu, form)
    valid = slice(graph.warmup_frames, None)
    assert graph.warmup_frames == (39 if form == "window" else 0)
    assert np.max(np.abs(streamed[valid] - offline[valid])) <= FLOAT_TOLERANCE


@pytest.mark.parametrize("form", ["stateful", "window"])
def test_dpi_sequence_model_takes_any_length(form, tmp_path):
    import onnxruntime as ort

    model = _random_dpi(form)
    write_onnx(dpi_graph(model, form, "sequence"), tmp_path / "seq.onnx", 64, dynamic_frames=True)
    session = ort.InferenceSession(str(tmp_path / "seq.onnx"), providers=["CPUExecutionProvider"])
    imu = _imu(333)  # not the traced length
    out = np.concatenate(session.run(None, {"imu": imu[None]})[:3], axis=2)[0]
    offline = _offline(model, imu, form)
    assert out.shape == (333, 10)
    assert np.max(np.abs(out[39:] - offline[39:])) <= FLOAT_TOLERANCE


def _parity(model_dir, data, tmp_path, capsys):
    out = tmp_path / "onnx"
    assert main(["export", "--model", str(model_dir), "--out", str(out), "--allow-worse"]) == 0  # 3 training steps
    assert main(["quantize", "--model", str(out), "--calibration-data", str(data), "--calibration-frames", "5000",
                 "--test-frames", "5000"]) == 0
    capsys.readouterr()
    assert main(["parity", "--model", str(out), "--data", str(data), "--split", "all", "--json"]) == 0
    return json.loads(capsys.readouterr().out), out


def _check_parity(result, out):
    assert result["frames"] >= 20_000 and result["enough_frames"]
    variants = result["variants"]
    assert set(variants) == {"onnx_float_T1", "onnx_float_T10", "onnx_float_sequence", "onnx_int8_T1", "onnx_int8_T10"}
    for label in ("onnx_float_T1", "onnx_float_T10", "onnx_float_sequence"):
        for name, error in variants[label]["errors"].items():
            assert error["max_abs"] <= FLOAT_TOLERANCE, (label, name, error)
    for label in ("onnx_int8_T1", "onnx_int8_T10"):
        assert abs(variants[label]["relative_change_vs_pytorch"]) <= 0.05, (label, variants[label])
    manifest = json.loads((out / "manifest.json").read_text())
    import onnx

    for name, entry in manifest["files"].items():  # float steps, sequence model and int8 twins alike
        if entry["role"] != "golden_vectors":
            onnx.checker.check_model(str(out / name), full_check=True)
    from imuedge.runtime.verify_model import verify_model

    assert verify_model(out)["passed"]  # the golden vectors export wrote, with the int8 tolerances quantize renewed
    return manifest


@pytest.mark.slow
def test_parity_of_a_ugdn_trained_here(tiny_auv_dir, tmp_path, capsys):
    from imuedge.train.config_schema import DataConfig, GyroModelConfig, GyroTrainConfig, OptimConfig
    from imuedge.train.gyro.training import train_gyro

    train_gyro(GyroTrainConfig(task="gyro", name="t", data=DataConfig(path=str(tiny_auv_dir)), model=GyroModelConfig(kind="ugdn"),
                               out=str(tmp_path / "m"), optim=OptimConfig(steps=3, batch_sequences=2, sequence_frames=1024)),
               progress=False)
    result, out = _parity(tmp_path / "m", tiny_auv_dir, tmp_path, capsys)
    manifest = _check_parity(result, out)
    assert result["metric"] == "aoe_deg" and manifest["model_kind"] == "ugdn"
    assert "model.sequence.onnx" in manifest["files"] and "model.T10.int8.onnx" in manifest["files"]


@pytest.mark.slow
@pytest.mark.parametrize("form", ["stateful", "window"])
def test_parity_of_a_dpi_lstm_trained_here(tiny_uav_dir, tmp_path, capsys, form):
    from imuedge.train.config_schema import DataConfig, DpiModelConfig, DpiOptimConfig, DpiTrainConfig
    from imuedge.train.dpi.training import train_dpi

    # the shipped size (hidden 128, > 100k parameters), so the int8 size target applies
    train_dpi(DpiTrainConfig(task="dpi", name="t", data=DataConfig(path=str(tiny_uav_dir)), out=str(tmp_path / "m"),
                             model=DpiModelConfig(form=form), optim=DpiOptimConfig(steps=3, batch_windows=16, tbptt_frames=50)),
              progress=False)
    result, out = _parity(tmp_path / "m", tiny_uav_dir, tmp_path, capsys)
    manifest = _check_parity(result, out)
    assert result["metric"] == "position_rmse_m" and manifest["form"] == form
    assert manifest["source_checkpoint"]["parameters"] > 100_000
    for name, entry in manifest["files"].items():
        if entry["role"] == "streaming_step_int8":
            assert entry["size_ratio_vs_float"] <= 0.35, (name, entry["size_ratio_vs_float"])


def test_the_t1_steps_are_built_without_layout_nodes(tmp_path):
    """The compact steps (export/streaming_converter.py): per-layer state and Y_h chaining leave no Split, Concat,
    Squeeze, Transpose or Reshape in the DPI-LSTM T = 1 step; the gyro step keeps one Concat per conv buffer."""
    import onnx

    from imuedge.export.streaming_onnx import gyro_graph
    from imuedge.train.models.gyro_denoiser import Ugdn

    residual = DpiLstm(hidden=32, branch_hidden=16, stateful=True, residual=True).eval()
    write_onnx(dpi_graph(residual, "stateful", "step"), tmp_path / "dpi.onnx", 1)
    ops = [n.op_type for n in onnx.load(str(tmp_path / "dpi.onnx")).graph.node]
    assert ops.count("LSTM") == 2 and not {"Split", "Concat", "Squeeze", "Transpose", "Reshape"} & set(ops[:-1])
    # 2 LSTM, MatMul+Add, GELU as 5 nodes (onnxruntime fuses them into one), one MatMul for both heads (an untrained
    # residual model's output bias is zero: no Add), the Split into the outputs
    assert ops == ["LSTM", "LSTM", "MatMul", "Add", "Div", "Erf", "Add", "Mul", "Mul", "MatMul", "Split"], ops
    write_onnx(gyro_graph(Ugdn().eval(), "step"), tmp_path / "ugdn.onnx", 1)
    ops = [n.op_type for n in onnx.load(str(tmp_path / "ugdn.onnx")).graph.node]
    assert ops.count("Concat") == 5 and ops.count("Slice") == 4 and "Squeeze" not in ops and ops[-1] == "MatMul", ops
