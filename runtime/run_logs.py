"""Each run's logs are its own: a run never writes over the one before it.

The configured paths (``log.recording``, its journal, ``log.mcap``, ``log.can_log``, ``log.status``) hold the
latest run. Before a run opens any of them, whatever an earlier run left there is moved aside under one name per
run, ``STEM.YYYYmmddTHHMMSSZ.SUFFIX`` (the UTC time that run last wrote; ``-2``, ``-3`` … where two share a
second), the way flight controllers name their logs per boot. A journal among them is a run that was killed
(a clean exit turns it into the recording): that is logged with the command that recovers it, because a service
restarted by ``Restart=on-failure`` is exactly the run nobody watched stop.

Retention is ``log.keep_runs`` earlier runs. Beyond it the oldest go first, runs already recovered (no journal,
or a journal whose recording sits beside it) before unrecovered ones, and an unrecovered one removed is said.
"""

from __future__ import annotations

import logging
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

from imuedge.core.errors import ConfigError
from imuedge.core.recording_journal import JOURNAL_SUFFIX, journal_path_for

log = logging.getLogger("imuedge.runtime")

RECORDING_SUFFIX = ".imurec.npz"
_RUN_TAG = re.compile(r"^\d{8}T\d{6}Z(?:-\d+)?$")


@dataclass
class EarlierRun:
    tag: str
    files: dict[str, Path] = field(default_factory=dict)  # log name → its file

    @property
    def unrecovered_journal(self) -> Path | None:
        journal = self.files.get("journal")
        return journal if journal is not None and "recording" not in self.files else None


def _split(path: Path) -> tuple[str, str]:
    """(stem, suffix): the project's double suffixes stay whole (``run.imurec.npz`` → ``run``, ``.imurec.npz``)."""
    for suffix in (RECORDING_SUFFIX, JOURNAL_SUFFIX):
        if path.name.endswith(suffix) and len(path.name) > len(suffix):
            return path.name[: -len(suffix)], suffix
    return path.stem, path.suffix


def _run_path(path: Path, tag: str) -> Path:
    stem, suffix = _split(path)
    return path.with_name(f"{stem}.{tag}{suffix}")


def configured_logs(log_cfg) -> dict[str, Path]:
    """Every file a run writes, by log name."""
    paths = {key: getattr(log_cfg, key) for key in ("recording", "mcap", "can_log", "status")}
    out = {key: Path(value).expanduser() for key, value in paths.items() if value}
    if "recording" in out:
        out["journal"] = journal_path_for(out["recording"])
    return out


def set_aside_earlier_run(log_cfg) -> EarlierRun | None:
    """Move what an earlier run left at the configured paths aside (one run name for all of it); then bound
    how many earlier runs are kept. Returns the run moved, or None when the paths were free."""
    logs = configured_logs(log_cfg)
    present = {key: path for key, path in logs.items() if path.is_file()}
    moved = None
    if present:
        tag = _free_tag(logs, _tag_for(max(path.stat().st_mtime for path in present.values())))
        moved = EarlierRun(tag)
        for key, path in present.items():
            target = _run_path(path, tag)
            try:
                os.replace(path, target)
            except OSError as exc:
                raise ConfigError(f"log.{key}: cannot move the earlier run's {path} aside to {target} "
                                  f"({exc.strerror or exc}); nothing was overwritten") from None
            moved.files[key] = target
        _say_moved(moved)
    _keep_newest(logs, log_cfg.keep_runs)
    return moved


def _tag_for(unix_s: float) -> str:
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(unix_s))


def _free_tag(logs: dict[str, Path], tag: str) -> str:
    candidate, n = tag, 1
    while any(_run_path(path, candidate).exists() for path in logs.values()):
        n += 1
        candidate = f"{tag}-{n}"
    return candidate


def _say_moved(run: EarlierRun) -> None:
    journal = run.unrecovered_journal
    if journal is not None:
        log.warning("an earlier run was killed before its clean exit: its journal (%d bytes) is now %s; recover it "
                    "with: imuedge recover %s  (or --out %s for its MCAP)", journal.stat().st_size, journal, journal,
                    journal.with_name(journal.name.removesuffix(JOURNAL_SUFFIX) + ".mcap"))
    log.info("the earlier run's logs are kept as %s", ", ".join(str(p) for p in run.files.values()))


def earlier_runs(logs: dict[str, Path]) -> list[EarlierRun]:
    """The runs kept beside the configured paths, oldest first."""
    runs: dict[str, EarlierRun] = {}
    for key, path in logs.items():
        stem, suffix = _split(path)
        if not path.parent.is_dir():
            continue
        for candidate in path.parent.iterdir():
            name = candidate.name
            if not (name.startswith(stem + ".") and name.endswith(suffix)):
                continue
            tag = name[len(stem) + 1: len(name) - len(suffix)]
            if _RUN_TAG.match(tag) and candidate.is_file():
                runs.setdefault(tag, EarlierRun(tag)).files[key] = candidate
    return [runs[tag] for tag in sorted(runs, key=_tag_order)]


def _tag_order(tag: str) -> tuple[str, int]:
    base, _, n = tag.partition("-")
    return base, int(n or 1)


def _keep_newest(logs: dict[str, Path], keep_runs: int) -> None:
    runs = earlier_runs(logs)
    excess = len(runs) - keep_runs
    if excess <= 0:
        return
    recovered = [run for run in runs if run.unrecovered_journal is None]
    unrecovered = [run for run in runs if run.unrecovered_journal is not None]
    for run in (recovered + unrecovered)[:excess]:
        if run.unrecovered_journal is not None:
            log.warning("log.keep_runs %d: removing the oldest kept run %s, never recovered (%s)", keep_runs, run.tag,
                        run.unrecovered_journal)
        for path in run.files.values():
            try:
                path.unlink()
            except OSError as exc:  # a file that cannot go stays; the run goes on
                log.warning("log.keep_runs: cannot remove %s (%s)", path, exc.strerror or exc)
