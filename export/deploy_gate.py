"""The deploy gate of ``imuedge export`` without a cross-validation: a model whose recorded test metric is worse than
what the user gets without it (rest calibration, or the raw gyro where there is no rest; Bias INS for DPI-LSTM) on
the same test recordings is refused unless ``--allow-worse``; the verdict goes into the manifest either way. A gyro
checkpoint that records both figures per test recording is judged by the margin gate of ``eval`` and ``cv``
(``train/evaluation/pipeline_gate.py``), paired per recording, with its words; an older one by its means."""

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
    if checkpoint.kind is not ModelKind.DPI_LSTM and model_value is not None and baseline_value is not None:
        verdict = _paired_verdict(metrics, baseline, metric)
        if verdict is not None:
            if not verdict.passes and not allow_worse:
                raise ModelError(f"deploy gate: {verdict.reason} on the checkpoint's test recordings; refusing to export "
                                 "(pass --allow-worse to export it anyway, recorded)")
            return DeployGate(metric, float(model_value), baseline, float(baseline_value), verdict.passes,
                              exported_anyway=not verdict.passes, reason=verdict.reason, margin=verdict.as_dict())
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


def _paired_verdict(metrics: dict, baseline: str, metric: str):
    """The margin gate over the test recordings where the checkpoint records the model's and the baseline's figure
    for each (None where it does not: a checkpoint trained before it kept them)."""
    from imuedge.train.evaluation.pipeline_gate import PairedUnit, gate_verdict

    model_rows = metrics.get("test_recordings") or {}
    baseline_rows = metrics.get("test_baselines", {}).get("per_recording_values") or {}
    units = [PairedUnit(name, None, float(model_rows[name][metric]), float(value)) for name, value in baseline_rows.items()
             if metric in model_rows.get(name, {})]
    return gate_verdict("model", baseline, units, metric, unit_name="recording") if units else None
