"""The seed models are causal, stream exactly like they run offline, and start as plain integration."""

import pytest

torch = pytest.importorskip("torch")

from imuedge.train.models import build_model  # noqa: E402

GYRO_KINDS = ["ugdn", "gyros_net"]


def _random_imu(frames: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.cat([0.5 * torch.randn(1, frames, 3, generator=g), 9.8 + torch.randn(1, frames, 3, generator=g)], dim=2)


def _trained_looking(model):
    """Random weights everywhere, so a test cannot pass because outputs are zero."""
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(0.3 * torch.randn(p.shape, generator=g))
    return model.eval()


@pytest.mark.parametrize("kind", GYRO_KINDS)
def test_changing_a_future_sample_moves_no_earlier_output(kind):
    model = _trained_looking(build_model(kind, {}))
    imu = _random_imu(700)
    changed = imu.clone()
    changed[0, 400] += 5.0
    with torch.no_grad():
        a, b = model(imu), model(changed)
    assert torch.equal(a[0, :400], b[0, :400])
    assert not torch.allclose(a[0, 400:], b[0, 400:])


@pytest.mark.parametrize("kind", GYRO_KINDS)
@pytest.mark.parametrize("chunk", [1, 7])
def test_streaming_steps_reproduce_the_offline_model(kind, chunk):
    model = _trained_looking(build_model(kind, {}))
    imu = _random_imu(140)
    with torch.no_grad():
        offline = model(imu)
        state = model.initial_state()
        outputs = []
        for start in range(0, 140, chunk):
            out, state = model.step(imu[:, start:start + chunk], state)
            outputs.append(out)
    assert torch.allclose(torch.cat(outputs, dim=1), offline, atol=1e-5)


def test_ugdn_buffers_match_the_design_receptive_field():
    model = build_model("ugdn", {})
    assert [tuple(b.shape[1:]) for b in model.initial_state()[:4]] == [(6, 6), (16, 24), (64, 96), (128, 6)]
    assert model.receptive_field_frames == 133
    assert build_model("gyros_net", {}).receptive_field_frames == 1 + 6 * (1 + 4 + 16 + 64)


@pytest.mark.parametrize("kind", GYRO_KINDS)
def test_untrained_gyro_model_outputs_its_input_rate(kind):
    model = build_model(kind, {}).eval()
    imu = _random_imu(300)
    with torch.no_grad():
        assert torch.allclose(model(imu), imu[..., :3], atol=1e-6)


def test_dpi_window_output_equals_the_sequence_output_at_the_window_end():
    model = _trained_looking(build_model("dpi_lstm", {"window_frames": 40}))
    imu = _random_imu(40)
    with torch.no_grad():
        window = model.forward_window(imu)
        sequence = model.forward_sequence(imu)
    assert torch.allclose(window[0], sequence[0][:, -1], atol=1e-5)
    assert torch.allclose(window[1], sequence[1][:, -1], atol=1e-5)
    assert torch.allclose(torch.linalg.norm(window[1], dim=-1), torch.ones(1), atol=1e-6)


def test_dpi_stateful_is_causal_and_splits_runs_exactly():
    model = _trained_looking(build_model("dpi_lstm", {"dual_branch": False}))
    imu = _random_imu(200)
    changed = imu.clone()
    changed[0, 150] -= 3.0
    with torch.no_grad():
        full = model.forward_sequence(imu)
        moved = model.forward_sequence(changed)
        first = model.forward_sequence(imu[:, :100])
        second = model.forward_sequence(imu[:, 100:], first[3])
    assert torch.equal(full[0][0, :150], moved[0][0, :150])
    assert torch.allclose(torch.cat([first[0], second[0]], dim=1), full[0], atol=1e-5)
