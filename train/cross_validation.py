"""``imuedge cv``: cross-validation of a gyro-model training config on recordings each fold has never seen.

Folds leave one group out — a BROAD bias cluster (trials grouped by their start-up rest bias, which is what
tells one power-up from another), or one recording (a TUM-VI room). Each fold trains from scratch on every
other group; early stopping validates on the held-out last part of *every* training recording
(``data.validation_segment_fraction``, 25 % unless the config sets it) through the config's validation metric, so
validation sees every training power-up and every motion, never the fold's test. Per fold and seed: the model
alone, the model's rates through the attitude filter, its learned calibration Ĉω alone and Ĉω's diagonal alone
through the filter, and the classical rows on the same recordings, all from ``imuedge eval``'s code, kept per
recording; then the mean and spread over folds and seeds, the spread of each entry of Ĉω, and the margin gate's
verdict (``train/evaluation/pipeline_gate.py``) — the one ``export --cv`` ships by. cv.json records the resolved
config and the hash of its training settings, so ``export`` can refuse a checkpoint trained otherwise.

Each (fold, seed) is a task: run in this process, in worker processes or on a Ray cluster
(``task_backends``; one training thread each, so results do not depend on what runs them), its
``result.json`` written atomically when it ends in a folder keyed by the hash of its resolved settings, so a
rerun on the same output folder runs only what has no result yet, and a rerun with other settings runs every
task again; a result that is not its task's (other settings, a metric that is no metric) is refused by name.
A task that fails twice is reported in the table as failed, with its error; the summary is over
the tasks that finished.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.core.atomic_files import write_text_atomic
from imuedge.core.errors import ConfigError, DataError
from imuedge.core.recording import Recording
from imuedge.core.rest_calibration import check_rest
from imuedge.train.config_schema import GyroTrainConfig
from imuedge.train.datasets.load import iter_recordings
from imuedge.train.evaluation.pipeline_gate import format_verdicts, generic_row, learned_verdicts, units_from_runs
from imuedge.train.task_backends import check_backend, execute_tasks

RESULT_FILE = "result.json"  # per task, written last: its presence means the task is done
CLUSTER_DISTANCE_RAD_S = np.deg2rad(0.08)  # BROAD's power-ups differ by ≥ 0.15 °/s, trials of one by ≤ 0.05 °/s
METRIC = "total_deg"
VALIDATION_SEGMENT_FRACTION = 0.25  # of each training recording, where the config sets none
# what does not change what a training learns (where it writes, its threads, its name) or is the fold's to set (its
# split, its seed, where the data lies)
_NOT_TRAINING_SETTINGS = {("out",), ("threads",), ("name",), ("seed",), ("data", "path"), ("data", "train"),
                          ("data", "test"), ("data", "validation"), ("data", "validation_segment_fraction")}


def training_settings(config: dict[str, Any]) -> dict[str, Any]:
    """A resolved config (``config_to_dict``) without what a fold sets or what does not change the training."""
    def strip(d: dict, path: tuple) -> dict:
        return {k: (strip(v, path + (k,)) if isinstance(v, dict) else v) for k, v in d.items()
                if path + (k,) not in _NOT_TRAINING_SETTINGS}
    return strip(config, ())


def training_settings_sha256(config: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(training_settings(config), sort_keys=True, default=str).encode()).hexdigest()


def settings_differences(a: dict[str, Any], b: dict[str, Any], prefix: str = "") -> list[str]:
    """The dotted keys whose training settings differ between two resolved configs, with both values."""
    a, b = (training_settings(a), training_settings(b)) if not prefix else (a, b)
    out = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key), b.get(key)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += settings_differences(va, vb, f"{prefix}{key}.")
        elif json.dumps(va, default=str) != json.dumps(vb, default=str):
            out.append(f"{prefix}{key}: {va!r} against {vb!r}")
    return out


@dataclasses.dataclass(frozen=True)
class Fold:
    name: str
    test: tuple[str, ...]  # recording names
    validation: tuple[str, ...] = ()  # whole validation recordings; none: the held-out end of each training one


def bias_clusters(recordings: list[Recording], rest_window_s: float,
                  distance_rad_s: float = CLUSTER_DISTANCE_RAD_S) -> list[list[str]]:
    """Recordings grouped by start-up rest bias (single linkage: a trial joins a group within ``distance_rad_s``)."""
    biases = {r.name: check_rest(r, rest_window_s).gyro_bias_rad_s for r in recordings}
    groups: list[list[str]] = []
    for name, bias in biases.items():
        near = [g for g in groups if min(np.linalg.norm(bias - biases[n]) for n in g) <= distance_rad_s]
        merged = [name] + [n for g in near for n in g]
        groups = [g for g in groups if g not in near] + [sorted(merged)]
    return sorted(groups)


def leave_one_group_out(groups: list[list[str]]) -> list[Fold]:
    """One fold per group, trained on every other group (validated on the held-out end of each of their recordings)."""
    if len(groups) < 2:
        raise ConfigError(f"cross-validation needs at least 2 groups (train, test), got {len(groups)}")
    return [Fold(f"{i}_{_fold_name(test)}", tuple(test)) for i, test in enumerate(groups)]  # index first: names unique


def _fold_name(test: list[str]) -> str:
    """"02-05-07+7" for BROAD trials 02_…, "dataset-room2" for a TUM-VI room."""
    ids = [n.split("_")[0] if len(test) > 1 else n for n in test]
    return "-".join(ids) if len(ids) <= 3 else "-".join(ids[:3]) + f"+{len(ids) - 3}"


def make_folds(kind: str, data: str, rest_window_s: float) -> list[Fold]:
    recordings = list(iter_recordings(data))
    if kind == "bias-clusters":
        return leave_one_group_out(bias_clusters(recordings, rest_window_s))
    if kind == "recordings":
        return leave_one_group_out([[r.name] for r in recordings])
    raise ConfigError(f"--folds {kind!r}: expected bias-clusters or recordings")


def _fold_config(cfg: GyroTrainConfig, fold: Fold, all_names: list[str], seed: int, out: Path) -> GyroTrainConfig:
    held = set(fold.test) | set(fold.validation)
    train = [n for n in all_names if n not in held]
    fraction = 0.0 if fold.validation else (cfg.data.validation_segment_fraction or VALIDATION_SEGMENT_FRACTION)
    data = dataclasses.replace(cfg.data, train=train + list(fold.validation), validation=list(fold.validation),
                               test=list(fold.test), validation_segment_fraction=fraction)
    return dataclasses.replace(cfg, data=data, seed=seed, out=str(out), name=f"{cfg.name}_{fold.name}_s{seed}")


@dataclasses.dataclass(frozen=True)
class CvTask:
    """One training and its evaluation: the unit ``--workers`` spreads and a rerun skips once it has a result."""

    cfg: GyroTrainConfig
    fold: Fold
    seed: int
    model_dir: str

    @property
    def result_file(self) -> Path:
        return Path(self.model_dir) / RESULT_FILE

    @property
    def label(self) -> str:
        return f"{self.fold.name} seed {self.seed}"


def run_task(task: CvTask) -> dict[str, Any]:
    """Train, score on the fold's held-out recordings, write ``result.json`` atomically (the resume marker)."""
    from imuedge.train.evaluate_trained_models import evaluate_models
    from imuedge.train.gyro.training import train_gyro

    started = time.perf_counter()
    payload = train_gyro(task.cfg, progress=False)
    train_s = time.perf_counter() - started
    evaluation = evaluate_models([task.model_dir], task.cfg.data.path, "test")["data"]
    kind = task.cfg.model.model_kind
    rows = {generic_row(method, kind): v[METRIC] for method, v in evaluation["mean"]["attitude"].items() if METRIC in v}
    per_recording = {r["recording"]: {generic_row(m, kind): v[METRIC] for m, v in r["attitude"].items() if METRIC in v}
                     for r in evaluation["recordings"]}
    result = {"fold": task.fold.name, "seed": task.seed, "settings_sha256": settings_sha256(task.cfg), "test": list(task.fold.test),
              "validation": payload["validation"]["parts"], "best_step": payload["validation"]["best_step"],
              "nothing_learned": payload["validation"]["nothing_learned"], "train_s": train_s,
              "calibration_matrix": _calibration_matrix(task.model_dir),
              "task_s": time.perf_counter() - started, METRIC: rows, "per_recording": per_recording}
    write_text_atomic(task.result_file, json.dumps(result, indent=1))
    return result


def _calibration_matrix(model_dir: str) -> list[list[float]] | None:
    """The trained model's Ĉω (3×3), None where it has none."""
    from imuedge.train.checkpoint import load_model

    model, _ = load_model(model_dir)
    if not hasattr(model, "calibration_matrix"):
        return None
    return model.calibration_matrix().detach().double().numpy().tolist()


def failed_row(task: CvTask, error: str) -> dict[str, Any]:
    """The row of a task that failed: in the table with its error, out of the summary."""
    return {"fold": task.fold.name, "seed": task.seed, "failed": error, METRIC: {}}


def settings_sha256(cfg: GyroTrainConfig) -> str:
    """The hash of a task's resolved settings (every override, its fold's split and its seed), without what does not
    change its result (where it writes, its threads): the key of its folder, so a result is never reused for
    other settings."""
    settings = dataclasses.asdict(cfg)
    for key in ("out", "threads", "name"):
        settings.pop(key, None)
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()


def make_tasks(cfg: GyroTrainConfig, folds: list[Fold], seeds: list[int], out_dir: Path, threads_per_task: int) -> list[CvTask]:
    """One task per (fold, seed), in a folder keyed by its settings' hash. Paths are made absolute: a worker's
    working directory is not the caller's (a Ray worker starts where its node was started)."""
    cfg = dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, path=str(Path(cfg.data.path).resolve())))
    all_names = [r.name for r in iter_recordings(cfg.data.path)]
    tasks = []
    for fold in folds:
        for seed in seeds:
            fold_cfg = _fold_config(cfg, fold, all_names, seed, Path("."))
            model_dir = Path(out_dir).resolve() / fold.name / f"seed{seed}_{settings_sha256(fold_cfg)[:12]}"
            fold_cfg = dataclasses.replace(fold_cfg, out=str(model_dir), threads=threads_per_task)
            tasks.append(CvTask(fold_cfg, fold, seed, str(model_dir)))
    return tasks


def _finished(task: CvTask) -> dict[str, Any] | None:
    """The task's result where it has one (None: run it); DataError for a result.json that is not this task's."""
    path = task.result_file
    if not path.is_file():
        return None
    try:
        result = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None  # torn or damaged bytes (results are written atomically): no result, the task runs again
    problem = result_problem(result, task)
    if problem:
        raise DataError(f"{path}: {problem}; remove it to run the task again")
    return result


def result_problem(result: Any, task: CvTask) -> str | None:
    """What makes ``result`` not this task's result, or None: the fold, seed and settings it was run with, and
    every metric a finite number ≥ 0 under a row name."""
    if not isinstance(result, dict):
        return f"a {type(result).__name__}, not a task's result"
    if result.get("fold") != task.fold.name or result.get("seed") != task.seed:
        return f"the result of fold {result.get('fold')!r} seed {result.get('seed')!r}, not {task.fold.name!r} seed {task.seed}"
    if result.get("settings_sha256") != settings_sha256(task.cfg):
        return "the result of other settings (its settings_sha256 differs)"
    rows = result.get(METRIC)
    if not isinstance(rows, dict) or not rows:
        return f"{METRIC!r} is {rows!r}, expected the rows' metrics"
    for row, value in rows.items():
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value < 0:
            return f"{METRIC} of {row!r} is {value!r}, expected a finite number ≥ 0"
    if not any(row.startswith("model") for row in rows):
        return f"no row of the model among {sorted(rows)}"
    return None


@dataclasses.dataclass(frozen=True)
class Execution:
    """Where and how the tasks run (``imuedge cv`` / ``imuedge sweep``'s --backend, --workers, --address)."""

    backend: str = "local"
    workers: int = 1
    address: str | None = None
    threads_per_task: int = 1

    def __post_init__(self) -> None:
        """Refused before any recording is read or any task runs."""
        check_backend(self.backend, self.address)


def run_tasks(tasks: list[CvTask], execution: Execution, progress=print, names: list[str] | None = None) -> list[dict[str, Any]]:
    """Every task's result, in the tasks' order: read back where ``result.json`` exists, run otherwise (one
    progress line per finished task, with an estimate of what is left). ``names``: what each progress line
    calls its task (default: fold and seed)."""
    names = names or [t.label for t in tasks]
    results: list[dict[str, Any] | None] = [_finished(t) for t in tasks]
    todo = [i for i, r in enumerate(results) if r is None]
    if len(todo) < len(tasks):
        progress(f"resuming: {len(tasks) - len(todo)} of {len(tasks)} tasks already have a result")
    started = time.perf_counter()
    finished_count = len(tasks) - len(todo)
    for count, (j, result) in enumerate(execute_tasks([tasks[i] for i in todo], run_task, failed_row, execution.backend,
                                                      execution.workers, execution.address, execution.threads_per_task), 1):
        i = todo[j]
        results[i] = result
        finished_count += 1
        left_s = (time.perf_counter() - started) / count * (len(todo) - count)
        progress(f"[{finished_count}/{len(tasks)}] {names[i]}: {_outcome(result)}; about {left_s / 60:.0f} min left")
    return results  # type: ignore[return-value]  — every slot is filled: execute_tasks yields each task once


def _outcome(result: dict[str, Any]) -> str:
    if "failed" in result:
        return f"FAILED {result['failed']}"
    return ", ".join(f"{k} {v:.2f}" for k, v in result[METRIC].items()) + f" ({result['train_s']:.0f} s training)"


def cv_result(cfg: GyroTrainConfig, folds: list[Fold], seeds: list[int], runs: list[dict[str, Any]]) -> dict[str, Any]:
    from imuedge.core.config import config_to_dict

    finished = [r for r in runs if "failed" not in r]
    summary = summarize(finished)
    resolved = config_to_dict(cfg)
    return {"config": cfg.name, "model_kind": cfg.model.model_kind, "metric": METRIC,
            "resolved_config": resolved, "config_sha256": training_settings_sha256(resolved),
            "folds": [dataclasses.asdict(f) for f in folds], "seeds": seeds, "runs": runs,
            "failed": [{"fold": r["fold"], "seed": r["seed"], "error": r["failed"]} for r in runs if "failed" in r],
            "summary": summary, "gate": gate_of(summary, finished),
            "gate_without_magnetometer": gate_of(summary, finished, magnetometer=False),
            "calibration_entries": calibration_spread(finished),
            "nothing_learned": sum(1 for r in finished if r.get("nothing_learned"))}


def gate_of(summary: dict[str, dict], runs: list[dict[str, Any]], magnetometer: bool = True) -> dict[str, Any]:
    """The margin gate over the runs: the baseline, a verdict per learned row, and the row it ships."""
    means = {row: s["mean"] for row, s in summary.items()}
    baseline, verdicts = learned_verdicts(means, lambda row, base: units_from_runs(runs, row, base, METRIC),
                                          magnetometer, METRIC)
    passing = [v.row for v in verdicts if v.passes]
    return {"baseline": baseline, "ships": passing[0] if passing else baseline,
            "verdicts": [v.as_dict() for v in verdicts]}


def calibration_spread(runs: list[dict[str, Any]]) -> dict[str, Any] | None:
    """Mean and std over folds × seeds of each entry of the trained Ĉω (None where the model has none)."""
    matrices = [np.array(r["calibration_matrix"]) for r in runs if r.get("calibration_matrix") is not None]
    if not matrices:
        return None
    stack = np.stack(matrices)
    return {"runs": len(matrices), "mean": stack.mean(axis=0).tolist(), "std": stack.std(axis=0).tolist()}


def cross_validate(cfg: GyroTrainConfig, folds: list[Fold], seeds: list[int], out_dir: str | Path,
                   progress=print, execution: Execution = Execution()) -> dict[str, Any]:
    """Every (fold, seed) trained and scored where ``execution`` says, skipping those with a result already
    under ``out_dir``; then the summary, written as cv.json."""
    out_dir = Path(out_dir)
    tasks = make_tasks(cfg, folds, seeds, out_dir, execution.threads_per_task)
    result = cv_result(cfg, folds, seeds, run_tasks(tasks, execution, progress))
    write_text_atomic(out_dir / "cv.json", json.dumps(result, indent=1))
    return result


def classical_cross_validation(cfg: GyroTrainConfig, folds: list[Fold], out_dir: str | Path,
                               progress=print) -> dict[str, Any]:
    """The pipelines that need no training — the raw and rest-calibrated gyro, open loop and through VQF 6D and
    9D, the baselines — scored on each fold's held-out recordings by ``imuedge cv``'s own code, on the same folds.
    Nothing is drawn, so one run per fold (no seeds); written as cv.json with ``classical_only``: what ``export
    --cv`` can ship as the identity form, in minutes where the trainings take hours."""
    from imuedge.train.evaluate_trained_models import attitude_scores, classical_attitudes
    from imuedge.train.evaluation.classical_baselines import mean_over_recordings

    wanted = {name for fold in folds for name in fold.test}
    recordings = {r.name: r for r in iter_recordings(cfg.data.path) if r.name in wanted}
    runs = []
    for fold in folds:
        started = time.perf_counter()
        results = []
        for name in fold.test:
            attitudes, notes = classical_attitudes(recordings[name], cfg.data.rest_window_s)
            results.append({"recording": name, "attitude": attitude_scores(recordings[name], attitudes, notes)})
        means = mean_over_recordings(results, "attitude")
        runs.append({"fold": fold.name, "seed": None, "test": list(fold.test), "validation": list(fold.validation),
                     "task_s": time.perf_counter() - started,
                     METRIC: {m: v[METRIC] for m, v in means.items() if METRIC in v},
                     "per_recording": {r["recording"]: {m: v[METRIC] for m, v in r["attitude"].items() if METRIC in v}
                                       for r in results}})
        progress(f"{fold.name}: {len(fold.test)} recordings scored in {runs[-1]['task_s']:.0f} s")
    result = {**cv_result(cfg, folds, [], runs), "classical_only": True}
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    write_text_atomic(Path(out_dir) / "cv.json", json.dumps(result, indent=1))
    return result


def summarize(runs: list[dict]) -> dict[str, dict[str, float]]:
    """Per method: mean and std over all runs (folds × seeds), the mean of the per-fold means, and per fold."""
    methods = sorted({m for r in runs for m in r[METRIC]}, key=lambda m: float(np.mean([r[METRIC][m] for r in runs if m in r[METRIC]])))
    out = {}
    for m in methods:
        values = [r[METRIC][m] for r in runs if m in r[METRIC]]
        per_fold = {}
        for r in runs:
            if m in r[METRIC]:
                per_fold.setdefault(r["fold"], []).append(r[METRIC][m])
        out[m] = {"mean": float(np.mean(values)), "std": float(np.std(values)), "runs": len(values),
                  "per_fold_mean": {f: float(np.mean(v)) for f, v in per_fold.items()}}
    return out


def _fold_legend(folds: list[dict[str, Any]]) -> list[str]:
    """Each column's fold with every recording it holds out, whole: a column head has room for neither."""
    return [f"  fold {i} ({f['name']}): held out {', '.join(f['test'])}" for i, f in enumerate(folds)]


def format_cv(result: dict[str, Any]) -> str:
    summary = result["summary"]
    folds = [f["name"] for f in result["folds"]]
    labels = [f"fold {i}" for i in range(len(folds))]
    method_width = max([len(m) for m in summary] + [26])
    runs = ("one run each: the pipelines that need no training" if result.get("classical_only")
            else f"{len(result['seeds'])} seeds")
    lines = [f"cross-validation of {result['config']}: {len(folds)} folds × {runs}, "
             f"{result['metric']} on each fold's held-out recordings (mean ± std over runs, then per fold)",
             f"{'method':{method_width}s} {'mean':>7s} {'std':>6s}  " + " ".join(f"{label:>8s}" for label in labels)]
    for method, s in summary.items():
        cells = " ".join(f"{s['per_fold_mean'].get(f, float('nan')):8.3f}" for f in folds)
        lines.append(f"{method:{method_width}s} {s['mean']:7.3f} {s['std']:6.3f}  {cells}")
    lines += _fold_legend(result["folds"])
    for failed in result.get("failed", []):
        lines.append(f"FAILED {failed['fold']} seed {failed['seed']}: {failed['error']}")
    gates = [("gate", "with a magnetometer"), ("gate_without_magnetometer", "without a magnetometer")]
    if result.get("gate") == result.get("gate_without_magnetometer"):  # no 9D row scored: one verdict
        gates = [("gate", "(no magnetometer rows)")]
    for key, sensors in gates:
        gate = result.get(key) or {}
        if gate.get("verdicts"):
            lines.append(format_verdicts(gate["verdicts"], f"margin gate {sensors}, against {gate['baseline']} (paired "
                                         "per run; a learned pipeline ships only where it is better on most folds by "
                                         "more than 2 standard errors):"))
        if gate.get("ships"):
            lines.append(f"ships {sensors}: {gate['ships']}")
    spread = result.get("calibration_entries")
    if spread:
        mean, std = np.array(spread["mean"]), np.array(spread["std"])
        lines.append(f"learned Ĉω over {spread['runs']} runs, each entry mean ± std (scale − 1 on the diagonal, in %):")
        for i in range(3):
            cells = [f"{100 * (mean[i, j] - (i == j)):+7.3f} ± {100 * std[i, j]:.3f}" for j in range(3)]
            lines.append("  " + "   ".join(cells))
    if result.get("nothing_learned"):
        lines.append(f"warning: in {result['nothing_learned']} runs early stopping kept the untrained model (step 0)")
    return "\n".join(lines)
