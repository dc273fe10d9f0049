"""Residual DPI-LSTM: the network corrects the window's own IMU preintegration. An untrained model is
Bias INS exactly; the vehicle's sample-by-sample preintegration and correction equal the offline ones;
the exported graphs (corrections only) match PyTorch; the runtime's pose equals the offline composition."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")

from imuedge.core.window_increments import RESIDUAL_OUTPUTS, WindowPreintegrator, apply_corrections  # noqa: E402
from imuedge.train.evaluation.preintegration import imu_increments  # noqa: E402
from imuedge.train.models.dpi_lstm import DpiLstm  # noqa: E402


def _imu(frames, seed=2):
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.normal(size=(frames, 3)), [0, 0, 9.8] + 2 * rng.normal(size=(frames, 3))], 1)


def _residual_model(form="window", seed=4):
    """A residual model with non-zero corrections (its last layers randomised, as training would leave them)."""
    torch.manual_seed(seed)
    model = DpiLstm(window_frames=40, hidden=32, branch_hidden=16, stateful=form == "stateful", residual=True)
    model.set_normalization(torch.tensor([0.0, 0, 0, 0, 0, 9.8]), torch.tensor([1.0, 1, 1, 3, 3, 3]), torch.zeros(6),
                            torch.tensor([0.01, 0.01, 0.01, 0.1, 0.1, 0.1]), torch.tensor([0.01, 0.01, 0.01]))
    with torch.no_grad():
        for layer in model._last_layers():
            layer.weight.normal_(0.0, 0.3)
            layer.bias.normal_(0.0, 0.3)
    return model.eval()


def test_window_preintegrator_equals_offline_preintegration():
    imu, dt = _imu(41), 0.002
    t = np.arange(41) * dt
    offline = imu_increments(t, imu[:, :3], imu[:, 3:], np.array([0]), np.array([40]))
    pre = WindowPreintegrator()
    for row in imu[:40]:
        pre.add(*map(float, row), dt)
    assert np.max(np.abs(np.array(pre.dq) - offline.dq[0])) <= 1e-12
    assert np.max(np.abs(np.array(pre.dv_m_s) - offline.dv_m_s[0])) <= 1e-12
    assert np.max(np.abs(np.array(pre.dp_m) - offline.dp_m[0])) <= 1e-12
    pre.reset()
    assert pre.dq == [1.0, 0.0, 0.0, 0.0] and pre.dv_m_s == [0.0] * 3 and pre.dp_m == [0.0] * 3


def test_numpy_corrections_equal_the_models_own_composition():
    model = _residual_model()
    windows = torch.from_numpy(_imu(8 * 40).reshape(8, 40, 6).astype(np.float32))
    rng = np.random.default_rng(1)
    base_dq = rng.normal(size=(8, 4))
    base_dq /= np.linalg.norm(base_dq, axis=1, keepdims=True)
    base = {"base_dq": base_dq, "base_dv": rng.normal(size=(8, 3)), "base_dp": rng.normal(size=(8, 3))}
    with torch.no_grad():
        heads = model.forward_window(windows)
        translation, quat, _ = model.to_increments(*heads, {k: torch.from_numpy(v).float() for k, v in base.items()})
    t, r = heads[0].double().numpy(), heads[1].double().numpy()
    dq, dv, dp = apply_corrections(base["base_dq"], base["base_dv"], base["base_dp"], t[:, :3], t[:, 3:], r)
    assert np.abs(r).max() > 1e-3  # the corrections are not trivially zero
    assert np.max(np.abs(translation.double().numpy() - np.hstack([dp, dv]))) <= 1e-5
    sign = np.sign(np.sum(quat.double().numpy() * dq, axis=1, keepdims=True))
    assert np.max(np.abs(quat.double().numpy() - sign * dq)) <= 1e-5


@pytest.mark.parametrize("form", ["window", "stateful"])
def test_untrained_residual_model_is_bias_ins(tiny_uav_dir, tmp_path, form):
    from imuedge.train.config_schema import DataConfig, DpiModelConfig, DpiOptimConfig, DpiTrainConfig
    from imuedge.train.dpi.training import train_dpi

    cfg = DpiTrainConfig(task="dpi", name="untrained", data=DataConfig(path=str(tiny_uav_dir)), out=str(tmp_path / form),
                         model=DpiModelConfig(hidden=16, branch_hidden=8, form=form, residual=True),
                         optim=DpiOptimConfig(steps=1, lr=0.0, batch_windows=4, tbptt_frames=20))
    payload = train_dpi(cfg, progress=False)
    assert payload["variant"] == "residual_dpi_lstm"
    ours, bias_ins = payload["metrics"]["test"], payload["metrics"]["test_all_methods"]["bias_ins"]
    assert ours["position"]["rmse"] == pytest.approx(bias_ins["position"]["rmse"], rel=1e-9)
    assert ours["attitude"]["rmse"] == pytest.approx(bias_ins["attitude"]["rmse"], rel=1e-9)


@pytest.mark.parametrize("form", ["window", "stateful"])
def test_residual_streaming_step_outputs_corrections_that_match_pytorch(form, tmp_path):
    import onnxruntime as ort

    from imuedge.export.dpi_onnx import dpi_graph
    from imuedge.export.streaming_onnx import write_onnx

    model = _residual_model(form)
    graph = dpi_graph(model, form, "step")
    assert graph.outputs == RESIDUAL_OUTPUTS
    write_onnx(graph, tmp_path / "step.onnx", 1)
    session = ort.InferenceSession(str(tmp_path / "step.onnx"), providers=["CPUExecutionProvider"])
    imu = _imu(200).astype(np.float32)
    state = {f"{n}_in": v.numpy() for n, v in graph.state.items()}
    streamed = []
    for row in imu:
        result = session.run(None, {"imu": row[None, None], **state})
        streamed.append(np.concatenate([r[0, 0] for r in result[:3]]))
        state = dict(zip(state, result[3:]))
    with torch.no_grad():
        x = torch.from_numpy(imu)[None]
        if form == "stateful":
            translation, rotation, _, _ = model.forward_sequence(x)
            offline = torch.cat([translation[0], rotation[0]], 1).numpy()[39:]
        else:
            translation, rotation, _ = model.forward_window(x[0].unfold(0, 40, 1).transpose(1, 2))
            offline = torch.cat([translation, rotation], 1).numpy()
    assert np.max(np.abs(np.array(streamed)[39:] - offline)) <= 1e-5
