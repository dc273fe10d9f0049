"""Every graph of a model directory checked against the PyTorch module it was converted from, before a file is
written: the T = 1 and chunked steps streamed with carried state and the whole-recording graph in one call, over a
simulated flight of ``CHECK_FRAMES`` frames (still start, fast motion, a held gap). A graph off by more than
``FLOAT_TOLERANCE`` on any output is refused, naming it: a conversion never ships silently wrong."""

from __future__ import annotations

import numpy as np
import onnxruntime
import torch

from imuedge.core.errors import ModelError
from imuedge.core.manifest import IMU_INPUT, state_input_name, state_output_name
from imuedge.export.compact_step import DYNAMIC_FRAMES

CHECK_FRAMES = 6000
FLOAT_TOLERANCE = 1e-5  # rad/s for a gyro model; the same absolute bound on every output


def check_frames(rate_hz: float, frames: int = CHECK_FRAMES) -> np.ndarray:
    """(frames, 6) float32: the golden vectors' simulated flight, long enough for the check."""
    from imuedge.export.golden_vectors import golden_frames

    imu, _ = golden_frames(rate_hz, rest_calibration=False, rest_window_s=1.0, min_frames=frames)
    return imu[:frames]


def _session(model) -> onnxruntime.InferenceSession:
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = 1
    return onnxruntime.InferenceSession(model.SerializeToString(), options, providers=["CPUExecutionProvider"])


def streamed_outputs(graph, imu: np.ndarray, chunk: int | None) -> dict[str, np.ndarray]:
    """``graph`` built for ``chunk`` frames (None: the whole recording in one call) run over ``imu`` [N, 6]."""
    built = graph.build(DYNAMIC_FRAMES if chunk is None else chunk)
    session = _session(built)
    names = list(graph.outputs)
    if chunk is None:
        return dict(zip(names, [v[0] for v in session.run(names, {IMU_INPUT: imu[None]})]))
    state = {n: v.detach().cpu().numpy().astype(np.float32) for n, v in graph.state.items()}
    fetch = names + [state_output_name(n) for n in state]
    parts = {n: [] for n in names}
    for start in range(0, len(imu) - len(imu) % chunk, chunk):
        values = session.run(fetch, {IMU_INPUT: imu[None, start:start + chunk], **{state_input_name(n): v for n, v in state.items()}})
        for n, v in zip(names, values):
            parts[n].append(v[0])
        state = dict(zip(state, values[len(names):]))
    return {n: np.concatenate(p) for n, p in parts.items()}


@torch.no_grad()
def module_outputs(module, names: list[str], imu: np.ndarray) -> dict[str, np.ndarray]:
    out = module.eval()(torch.from_numpy(imu).unsqueeze(0))
    out = out if isinstance(out, (tuple, list)) else (out,)
    return {n: o[0].double().numpy() for n, o in zip(names, out)}


def check_graphs_against_module(step, sequence, chunks: tuple[int, ...], rate_hz: float) -> dict[str, float]:
    """{graph: max |ONNX − PyTorch| over every output and valid frame}; ModelError naming the first graph off by more
    than ``FLOAT_TOLERANCE``. ``sequence.module`` (imu → outputs, whole recording) is the reference."""
    imu = check_frames(rate_hz)
    names = list(step.outputs)
    reference = module_outputs(sequence.module, names, imu)
    warmup = step.warmup_frames
    errors = {}
    for label, graph, chunk in [*((f"T = {c} step", step, c) for c in chunks), ("whole-recording graph", sequence, None)]:
        outputs = streamed_outputs(graph, imu, chunk)
        worst = max(float(np.max(np.abs(outputs[n][warmup:] - reference[n][warmup:len(outputs[n])]))) for n in names)
        if not np.isfinite(worst) or worst > FLOAT_TOLERANCE:
            raise ModelError(f"the {label} differs from the PyTorch module by {worst:.3g} (max over {len(imu):,} frames, "
                             f"tolerance {FLOAT_TOLERANCE:g}); nothing written — a converter rule is wrong for this model")
        errors[label] = worst
    return errors


NEGLIGIBLE_NETWORK_RAD_S = 1e-4  # a network correction this small beside the calibration changes no metric here


@torch.no_grad()
def what_it_learned(module, imu: np.ndarray) -> dict:
    """A gyro model measured on the check frames: the RMS of its change to the gyro, whether it is the identity,
    and for a denoiser with a calibration matrix the RMS of its network correction alone — with a sentence for each
    finding a user must not miss (nothing learned; a network whose correction is negligible beside its calibration)."""
    x = torch.from_numpy(imu).unsqueeze(0)
    out = module.eval()(x)[0].double().numpy()
    gyro = imu[:, :3].astype(np.float64)
    change = float(np.sqrt(np.mean((out - gyro) ** 2)))
    found = {"change_to_gyro_rms_rad_s": change, "identity": bool(np.max(np.abs(out - gyro)) <= FLOAT_TOLERANCE / 10),
             "warnings": []}
    if found["identity"]:
        found["warnings"].append("the step computes the identity: its output is its gyro input (nothing was learned, "
                                 "or a classical pipeline ships as an identity step)")
    if hasattr(module, "calibration_matrix") and hasattr(module, "blocks") and len(module.blocks):
        calibrated = gyro @ module.calibration_matrix().double().numpy().T
        network = float(np.sqrt(np.mean((out - calibrated) ** 2)))
        found["network_correction_rms_rad_s"] = network
        if network < NEGLIGIBLE_NETWORK_RAD_S and not found["identity"]:
            found["warnings"].append(f"the network's correction is {network:.2g} rad/s RMS beside its calibration's "
                                     f"{float(np.sqrt(np.mean((calibrated - gyro) ** 2))):.2g}: the gain is the learned "
                                     "calibration matrix, not the network")
    return found
