"""``imuedge sweep``: training settings compared by the same cross-validation as ``imuedge cv``.

A grid (``--grid KEY=V1,V2``, every combination) or a random draw of ``--samples`` of its combinations. Every
(setting, fold, seed) is one task of the cross-validation's task list, so all of them spread over the same
backend at once (worker processes or a Ray cluster) rather than one setting after another; each setting keeps
its own folder (its tasks' results, its cv.json) under the output folder, so a rerun resumes.

Why not Ray Tune: a Tune trial is one setting, which would run its folds and seeds one after another inside
the trial and keep its own checkpoints beside ours; a grid of independent trainings needs no search
algorithm or scheduler, only the tasks, which Ray core runs directly.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.core.atomic_files import write_text_atomic
from imuedge.core.errors import ConfigError
from imuedge.train.cross_validation import Execution, cv_result, make_folds, make_tasks, run_tasks
from imuedge.train.run import resolve_config

MAX_FOLDER_CHARACTERS = 200
# keys a config has that the cross-validation sets per task, or that change no result
NOT_TRAINING_SETTINGS = {"seed": "each setting is trained with every seed of --seeds",
                         "out": "each setting's models go in its own folder under --out",
                         "name": "a name changes no result", "threads": "threads change no result"}
MODEL_ROW_PREFIX = "model"  # the rows a training setting changes; the classical rows are the same for all


@dataclasses.dataclass(frozen=True)
class Setting:
    overrides: tuple[str, ...]  # SECTION.KEY=VALUE, as --set takes them

    @property
    def label(self) -> str:
        return " ".join(self.overrides)

    @property
    def folder(self) -> str:
        """A folder name from the overrides themselves, so a rerun finds a setting's results whatever the grid's order;
        where the name would be cut (over MAX_FOLDER_CHARACTERS) or changed (characters a file name cannot hold), the
        hash of the overrides makes it this setting's alone."""
        joined = ",".join(self.overrides)
        readable = re.sub(r"[^A-Za-z0-9._=+-]", "_", joined)
        if readable == joined and len(readable) <= MAX_FOLDER_CHARACTERS:
            return readable
        return readable[: MAX_FOLDER_CHARACTERS - 13] + "-" + hashlib.sha256(joined.encode()).hexdigest()[:12]


def parse_grid(items: list[str]) -> dict[str, list[str]]:
    grid: dict[str, list[str]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        choices = [v.strip() for v in values.split(",") if v.strip()]
        if not sep or not key.strip() or not choices:
            raise ConfigError(f"--grid {item!r}: expected SECTION.KEY=V1,V2,…")
        if key.strip() in grid:
            raise ConfigError(f"--grid {key.strip()}: given twice")
        if key.strip().startswith("data.") or key.strip() == "task":
            raise ConfigError(f"--grid {key.strip()}: the folds come from the data; sweep training settings, not the data")
        if key.strip() in NOT_TRAINING_SETTINGS:
            raise ConfigError(f"--grid {key.strip()}: {NOT_TRAINING_SETTINGS[key.strip()]}; sweep training settings")
        grid[key.strip()] = choices
    if not grid:
        raise ConfigError("imuedge sweep needs at least one --grid KEY=V1,V2")
    return grid


def settings_of(grid: dict[str, list[str]], samples: int | None = None, sample_seed: int = 0) -> list[Setting]:
    """Every combination, in the grid's order; or ``samples`` of them drawn without replacement (random search)."""
    combos = [tuple(f"{k}={v}" for k, v in zip(grid, values)) for values in itertools.product(*grid.values())]
    if samples is not None and samples < len(combos):
        chosen = np.random.default_rng(sample_seed).choice(len(combos), size=samples, replace=False)
        combos = [combos[i] for i in sorted(chosen)]
    return [Setting(c) for c in combos]


def sweep(config: str, base_overrides: list[str], grid: dict[str, list[str]], fold_kind: str, seeds: list[int],
          out_dir: str | Path, execution: Execution, max_folds: int | None = None, samples: int | None = None,
          sample_seed: int = 0, rank_by: str | None = None, progress=print) -> dict[str, Any]:
    """Cross-validate every setting (one task list for all), write each setting's cv.json and sweep.json."""
    out_dir = Path(out_dir)
    settings = settings_of(grid, samples, sample_seed)
    configs = [resolve_config(config, base_overrides + list(s.overrides)) for s in settings]
    if any(c.task != "gyro" for c in configs):
        raise ConfigError(f"{config}: imuedge sweep runs gyro-model configs (task: gyro)")
    folds = make_folds(fold_kind, configs[0].data.path, configs[0].data.rest_window_s)[:max_folds]
    tasks, names, owner = [], [], []
    for k, (setting, cfg) in enumerate(zip(settings, configs)):
        for task in make_tasks(cfg, folds, seeds, out_dir / setting.folder, execution.threads_per_task):
            tasks.append(task)
            names.append(f"{setting.label}: {task.label}")
            owner.append(k)
    runs = run_tasks(tasks, execution, progress, names)
    rows = []
    for k, (setting, cfg) in enumerate(zip(settings, configs)):
        result = cv_result(cfg, folds, seeds, [r for r, o in zip(runs, owner) if o == k])
        write_text_atomic(out_dir / setting.folder / "cv.json", json.dumps(result, indent=1))
        rows.append({"setting": list(setting.overrides), "folder": setting.folder, "summary": result["summary"],
                     "failed": result["failed"]})
    ranked = rank(rows, rank_by)
    sweep_result = {"config": config, "base_overrides": base_overrides, "grid": grid, "folds": [f.name for f in folds],
                    "seeds": seeds, "metric": "total_deg", "rank_by": rank_by or f"best {MODEL_ROW_PREFIX}* row",
                    "settings": ranked}
    write_text_atomic(out_dir / "sweep.json", json.dumps(sweep_result, indent=1))
    return sweep_result


def rank_value(summary: dict[str, dict[str, float]], rank_by: str | None) -> float:
    """The setting's score: the row ``rank_by``, or its best model row (what the gate could ship from it)."""
    if rank_by is not None:
        return summary[rank_by]["mean"] if rank_by in summary else float("inf")
    means = [s["mean"] for row, s in summary.items() if row.startswith(MODEL_ROW_PREFIX)]
    return min(means) if means else float("inf")


def rank(rows: list[dict[str, Any]], rank_by: str | None) -> list[dict[str, Any]]:
    """Best first (a setting with no finished task last); ties keep the grid's order."""
    scored = [dict(row, rank_value=rank_value(row["summary"], rank_by)) for row in rows]
    return sorted(scored, key=lambda r: r["rank_value"])


def format_sweep(result: dict[str, Any]) -> str:
    settings = result["settings"]
    pipelines = sorted({p for s in settings for p in s["summary"]},
                       key=lambda p: min(s["summary"][p]["mean"] for s in settings if p in s["summary"]))
    width = max([len("setting")] + [len(" ".join(s["setting"])) for s in settings])
    lines = [f"sweep of {result['config']}: {len(settings)} settings × {len(result['folds'])} folds × "
             f"{len(result['seeds'])} seeds, {result['metric']} on each fold's held-out recordings (mean ± std over "
             f"folds and seeds); best first by {result['rank_by']}",
             f"{'setting':{width}s} " + " ".join(f"{p:>{max(len(p), 15)}s}" for p in pipelines)]
    for s in settings:
        cells = [f"{s['summary'][p]['mean']:.3f} ± {s['summary'][p]['std']:.3f}" if p in s["summary"] else "—"
                 for p in pipelines]
        lines.append(f"{' '.join(s['setting']):{width}s} " + " ".join(f"{c:>{max(len(p), 15)}s}" for c, p in zip(cells, pipelines)))
    for s in settings:
        for failed in s["failed"]:
            lines.append(f"FAILED {' '.join(s['setting'])}: {failed['fold']} seed {failed['seed']}: {failed['error']}")
    return "\n".join(lines)
