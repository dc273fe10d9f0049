"""``imuedge cv``: cross-validation of a gyro-model training config on recordings each fold has never seen.

Folds leave one group out — a BROAD bias cluster (trials grouped by their start-up rest bias, which is what
tells one power-up from another), or one recording (a TUM-VI room). Each fold trains from scratch on every
other group except its validation group, which is a *different* group again (the smallest one left), so early
stopping never sees the fold's test. Per fold and seed: the model alone, the model's rates through the
attitude filter, its learned calibration Ĉω alone through the filter, and the classical rows on the same
recordings, all from ``imuedge eval``'s code; then the mean and spread over folds and seeds.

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
import os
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
from imuedge.train.task_backends import check_backend, execute_tasks

RESULT_FILE = "result.json"  # per task, written last: its presence means the task is done
CLUSTER_DISTANCE_RAD_S = np.deg2rad(0.08)  # BROAD's power-ups differ by ≥ 0.15 °/s, trials of one by ≤ 0.05 °/s
METRIC = "total_deg"


@dataclasses.dataclass(frozen=True)
class Fold:
    name: str
    test: tuple[str, ...]  # recording names
    validation: tuple[str, ...]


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
    """One fold per group; its validation group is the smallest other group (ties: the first)."""
    if len(groups) < 3:
        raise ConfigError(f"cross-validation needs at least 3 groups (train, validation, test), got {len(groups)}")
    folds = []
    for i, test in enumerate(groups):
        others = [g for j, g in enumerate(groups) if j != i]
        validation = min(others, key=len)
        folds.append(Fold(f"{i}_{_fold_name(test)}", tuple(test), tuple(validation)))  # index first: names stay unique
    return folds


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
    data = dataclasses.replace(cfg.data, train=train + list(fold.validation), validation=list(fold.validation),
                               test=list(fold.test))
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
    train_gyro(task.cfg, progress=False)
    train_s = time.perf_counter() - started
    means = evaluate_models([task.model_dir], task.cfg.data.path, "test")["data"]["mean"]["attitude"]
    rows = {_generic(method, task.cfg.model.model_kind): v[METRIC] for method, v in means.items() if METRIC in v}
    result = {"fold": task.fold.name, "seed": task.seed, "settings_sha256": settings_sha256(task.cfg), "test": list(task.fold.test),
              "validation": list(task.fold.validation), "train_s": train_s,
              "task_s": time.perf_counter() - started, METRIC: rows}
    write_text_atomic(task.result_file, json.dumps(result, indent=1))
    return result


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
    return {"config": cfg.name, "model_kind": cfg.model.model_kind, "metric": METRIC,
            "folds": [dataclasses.asdict(f) for f in folds], "seeds": seeds, "runs": runs,
            "failed": [{"fold": r["fold"], "seed": r["seed"], "error": r["failed"]} for r in runs if "failed" in r],
            "summary": summarize([r for r in runs if "failed" not in r])}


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
                     METRIC: {m: v[METRIC] for m, v in means.items() if METRIC in v}})
        progress(f"{fold.name}: {len(fold.test)} recordings scored in {runs[-1]['task_s']:.0f} s")
    result = {**cv_result(cfg, folds, [], runs), "classical_only": True}
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    write_text_atomic(Path(out_dir) / "cv.json", json.dumps(result, indent=1))
    return result


def _generic(method: str, kind: str) -> str:
    """The model's rows under one name whatever its kind ("model", "model+vqf", …), so folds aggregate."""
    return "model" + method[len(kind):] if method.startswith(kind) else method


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


def _column_labels(folds: list[str]) -> list[str]:
    """Fold names without what they all share ("0_dataset-room1_512_16" … → "0_1_512_16"), at most 14 characters."""
    index = [f.split("_", 1)[0] for f in folds]
    rest = [f.split("_", 1)[1] if "_" in f else f for f in folds]
    common = os.path.commonprefix(rest) if len(rest) > 1 else ""
    return [f"{i}_{r[len(common):] or r}"[:14] for i, r in zip(index, rest)]


def format_cv(result: dict[str, Any]) -> str:
    summary = result["summary"]
    folds = [f["name"] for f in result["folds"]]
    labels = _column_labels(folds)
    runs = ("one run each: the pipelines that need no training" if result.get("classical_only")
            else f"{len(result['seeds'])} seeds")
    lines = [f"cross-validation of {result['config']}: {len(folds)} folds × {runs}, "
             f"{result['metric']} on each fold's held-out recordings (mean ± std over runs, then per fold)",
             f"{'method':26s} {'mean':>7s} {'std':>6s}  " + " ".join(f"{label:>14s}" for label in labels)]
    for method, s in summary.items():
        cells = " ".join(f"{s['per_fold_mean'].get(f, float('nan')):14.3f}" for f in folds)
        lines.append(f"{method:26s} {s['mean']:7.3f} {s['std']:6.3f}  {cells}")
    for failed in result.get("failed", []):
        lines.append(f"FAILED {failed['fold']} seed {failed['seed']}: {failed['error']}")
    return "\n".join(lines)
