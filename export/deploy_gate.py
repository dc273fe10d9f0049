"""The deploy gate of ``imuedge export``: a model whose recorded test metric is worse than what the user gets
without it (rest calibration, or the raw gyro where there is no rest; Bias INS for DPI-LSTM) on the same test
recordings is refused unless ``--allow-worse``; the verdict goes into the manifest either way."""

from __future__ import annotations

from imuedge.core.errors import ModelError
from imuedge.core.manifest import DeployGate, ModelKind
from imuedge.train.checkpoint_description import CheckpointDescription
from imuedge.train.evaluation.baseline_scores import DPI_GATE_METRIC, GYRO_GATE_METRIC


def deploy_gate(checkpoint: CheckpointDescription, allow_worse: bool) -> DeployGate:
    """The verdict for ``checkpoint``; ModelError when it fails (or cannot be judged) and ``allow_worse`` is off."""
    metrics = checkpoint.metrics
    if checkpoint.kind is ModelKind.DPI_LSTM:
        methods = metrics.get("test_all_methods", {})
        baseline = "bias_ins" if "rmse" in methods.get("bias_ins", {}).get("position", {}) else "direct_ins"
        model_value = metrics.get("test", {}).get("position", {}).get(DPI_GATE_METRIC)
        baseline_value = methods.get(baseline, {}).get("position", {}).get(DPI_GATE_METRIC)
        metric = f"position_{DPI_GATE_METRIC}_m"
    else:
        recorded = metrics.get("test_baselines", {}).get("rest_calibrated_or_raw", {})
        baseline = "rest_calibrated_or_raw"
        model_value, baseline_value = metrics.get("test", {}).get(GYRO_GATE_METRIC), recorded.get(GYRO_GATE_METRIC)
        metric = GYRO_GATE_METRIC
    if model_value is None or baseline_value is None:
        if not allow_worse:
            raise ModelError("the checkpoint records no baseline on its test split to judge it against (trained before "
                             "the deploy gate); retrain it, or export with --allow-worse")
        return DeployGate(metric, model_value, baseline, baseline_value, passes=False, exported_anyway=True)
    passes = model_value <= baseline_value
    if not passes and not allow_worse:
        raise ModelError(f"deploy gate: test {metric} {model_value:.4g} is worse than {baseline} {baseline_value:.4g} on "
                         "the same recordings; refusing to export (pass --allow-worse to export it anyway, recorded)")
    return DeployGate(metric, float(model_value), baseline, float(baseline_value), passes, exported_anyway=not passes)
