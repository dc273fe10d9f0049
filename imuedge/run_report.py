"""``imuedge report RUN``: one page for a vehicle run, as PX4's Flight Review turns a log into a page.

RUN is the run's ``.imurec.npz`` or ``.mcap`` (``imuedge run``'s ``log.recording`` / ``log.mcap``, ``imuedge replay``
or ``imuedge recover``); beside an ``.imurec.npz`` the run's ``.mcap`` of the same stem is read for the health over
time (the npz holds only the final counts). ``--reference LOG`` (any recording imuedge reads) scores the attitude
(and position) the runtime sent with ``imuedge eval``'s metrics (``train/evaluation/run_scores.py`` says how the rows
are matched and aligned).

The page (``report.html``) is one file with no outside resource; its PNGs lie beside it. Panels: the samples read and
the outputs sent per second, the angular rate in and out, attitude against the reference with its total / heading /
inclination errors, position against the reference, health mode and faults over time, the latency histogram with
the deadline and its misses, and the model directory and config that ran. Every number on the page is also in
``report.json``.
"""

from __future__ import annotations

import html
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.core.errors import DataError
from imuedge.core.recording import Recording

PANELS = ("rates", "angular_rate", "attitude", "position", "health", "latency", "model")
HEALTH_TOPIC = "/imuedge/health"


@dataclass
class RunLog:
    path: Path
    recording: Recording
    health_over_time: list[tuple[float, str, dict[str, int]]] | None  # (s since the first sample, mode, counts)
    health_from: str


def _read_one(path: Path) -> Recording:
    from imuedge.train.datasets.load import find_recordings

    found = find_recordings(path)
    if len(found) != 1:
        raise DataError(f"{path}: holds {len(found)} recordings ({', '.join(p.name for p, _ in found[:5])}); "
                        "give one file")
    return found[0][1](found[0][0])


def _mcap_beside(path: Path) -> Path | None:
    if path.suffix == ".mcap":
        return path
    stem = path.name[: -len(".imurec.npz")] if path.name.endswith(".imurec.npz") else path.stem
    candidate = path.with_name(stem + ".mcap")
    return candidate if candidate.is_file() else None


def _health_over_time(mcap: Path, t_s: np.ndarray) -> list[tuple[float, str, dict[str, int]]]:
    """Each health message on the run's own time axis: at the row it had processed up to. Its stamp is the wall
    clock, which a replay faster or slower than real time (``sim stream --speed 2``) does not share with the
    samples' stamps (the sample index × period)."""
    from imuedge.core.mcap_log import read_json_messages_whole_or_cut

    messages, _ = read_json_messages_whole_or_cut(mcap)
    out = []
    for _, m in messages.get(HEALTH_TOPIC, []):
        counts = {k: int(v) for k, v in m["counts"].items()}
        rows = counts.get("samples_ok", 0) + counts.get("samples_filled", 0)
        at = t_s[min(max(rows, 1), len(t_s)) - 1] if len(t_s) else 0.0
        out.append((float(at), str(m["mode"]), counts))
    return out


def read_run(path: str | Path) -> RunLog:
    path = Path(path)
    recording = _read_one(path)
    if "quat_out" not in recording.extras:
        raise DataError(f"{path}: not a run's recording (it has no runtime outputs): give the .imurec.npz or .mcap "
                        "that imuedge run, replay or recover wrote; a dataset goes to --reference")
    mcap = _mcap_beside(path)
    if mcap is None:
        return RunLog(path, recording, None, f"no {path.name.split('.')[0]}.mcap beside it: final counts only")
    health = _health_over_time(mcap, recording.t_s)
    npz = path.with_name(path.name.split(".")[0] + ".imurec.npz")
    if path.suffix == ".mcap" and npz.is_file():  # the recording's header holds the config and the final counts
        recording.meta = {**_read_one(npz).meta, **recording.meta}
    if health and "health" not in recording.meta:  # the MCAP alone: its last health message is the final count
        recording.meta["health"] = {"mode": health[-1][1], **health[-1][2]}
    return RunLog(path, recording, health, str(mcap.name))


# ---- numbers -------------------------------------------------------------------------------------------------


def per_second(t_s: np.ndarray, selected: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(bin starts s, count per second) of the rows ``selected``, in whole-second bins of the run's time."""
    edges = np.arange(np.floor(t_s[0]), t_s[-1] + 1.0 + period_s, 1.0)
    counts, _ = np.histogram(t_s[selected], bins=edges)
    return edges[:-1], counts


def lost_rows(sample_index: np.ndarray) -> int:
    return int(np.sum(np.maximum(np.diff(sample_index) - 1, 0))) if sample_index.size > 1 else 0


def summarise(run: RunLog, scored, deadline_s: float | None) -> dict[str, Any]:
    r = run.recording
    sent = np.asarray(r.extras.get("sent", np.ones(r.n_samples)), bool)
    latency_us = np.asarray(r.extras.get("latency_s", np.full(r.n_samples, -1.0)), float) * 1e6
    measured = latency_us[sent & (latency_us >= 0)]
    index = np.asarray(r.extras["sample_index"], float).round().astype(np.int64)
    meta_health = r.meta.get("health", {})
    out: dict[str, Any] = {
        "run": str(run.path), "model": r.meta.get("model"), "rate_hz": r.rate_hz,
        "duration_s": float(r.t_s[-1] - r.t_s[0]) if r.n_samples > 1 else 0.0,
        "rows": r.n_samples, "outputs_sent": int(sent.sum()), "samples_missing_between_rows": lost_rows(index),
        "fallback_rows": int(np.sum(np.asarray(r.extras.get("fallback", 0), bool))),
        "filled_or_catch_up_rows": int(np.sum(np.asarray(r.extras.get("filled_or_catch_up", 0), bool))),
        "latency_us": ({"p50": float(np.percentile(measured, 50)), "p99": float(np.percentile(measured, 99)),
                        "max": float(measured.max()), "n": int(measured.size)} if measured.size else None),
        "deadline_us": None if deadline_s is None else deadline_s * 1e6,
        "deadline_misses": meta_health.get("deadline_miss"),
        "faults": {k: v for k, v in meta_health.items() if isinstance(v, int) and v and k in _FAULT_NAMES},
        "final_mode": meta_health.get("mode"), "health_from": run.health_from,
    }
    if scored is not None:
        out["attitude_deg"] = scored.attitude
        out["heading_aligned_by_deg"] = scored.heading_offset_deg
        out["position_m"] = scored.position
    return out


def _fault_names() -> frozenset[str]:
    from imuedge.runtime.health import FAULT_CODES

    return frozenset(FAULT_CODES)


_FAULT_NAMES = _fault_names()


def deadline_of(config: dict | None, rate_hz: float) -> float | None:
    """The deadline the run had: its config's estimator.deadline_s, else the runtime's default share of a period."""
    from imuedge.runtime.estimator import DEFAULT_DEADLINE_PERIODS

    if not config:
        return None
    given = (config.get("estimator") or {}).get("deadline_s")
    return float(given) if given is not None else DEFAULT_DEADLINE_PERIODS / rate_hz


# ---- plots ---------------------------------------------------------------------------------------------------


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    _pyplot().close(fig)
    return path.name


def plot_rates(out: Path, r: Recording) -> str:
    plt = _pyplot()
    period = 1.0 / r.rate_hz
    sent = np.asarray(r.extras.get("sent", np.ones(r.n_samples)), bool)
    fig, ax = plt.subplots(figsize=(10, 3.2))
    t, read = per_second(r.t_s, np.ones(r.n_samples, bool), period)
    ax.step(t, read, where="post", label="samples read per second")
    t, sent_count = per_second(r.t_s, sent, period)
    ax.step(t, sent_count, where="post", label="outputs sent per second")
    ax.axhline(r.rate_hz, color="k", lw=0.6, ls=":", label=f"model rate {r.rate_hz:g} Hz")
    ax.set(xlabel="s since the first sample", ylabel="per second", title="rates in and out")
    ax.legend(fontsize=8, loc="lower right")
    return _save(fig, out / "rates.png")


def plot_angular_rate(out: Path, r: Recording) -> str:
    plt = _pyplot()
    sent = np.asarray(r.extras.get("sent", np.ones(r.n_samples)), bool)
    rate_out = np.asarray(r.extras.get("rate_out_rad_s"), float)
    fig, axes = plt.subplots(3, 1, figsize=(10, 6), sharex=True)
    for axis, ax in enumerate(axes):
        ax.plot(r.t_s, np.degrees(r.gyr_rad_s[:, axis]), lw=0.6, label="gyro read")
        ax.plot(r.t_s[sent], np.degrees(rate_out[sent, axis]), lw=0.6, label="rate sent")
        ax.set_ylabel(f"{'xyz'[axis]} (°/s)")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title("angular rate in and out (body frame)")
    axes[-1].set_xlabel("s since the first sample")
    return _save(fig, out / "angular_rate.png")


def plot_attitude(out: Path, r: Recording, scored, not_scored: str | None = None) -> str:
    from imuedge.core.rotations import quat_to_euler_rpy

    plt = _pyplot()
    sent = np.asarray(r.extras.get("sent", np.ones(r.n_samples)), bool)
    fig, axes = plt.subplots(4, 1, figsize=(10, 8.5), sharex=True)
    quat = scored.quat_aligned if scored is not None else np.asarray(r.extras["quat_out"], float)
    rpy_out = np.degrees(quat_to_euler_rpy(np.where(np.isfinite(quat), quat, [1.0, 0, 0, 0])))
    for axis, name in enumerate(("roll", "pitch", "yaw")):
        axes[axis].plot(r.t_s[sent], rpy_out[sent, axis], lw=0.7, label="run (sent)")
        if scored is not None:
            ref = np.where(np.isfinite(scored.quat_ref), scored.quat_ref, [1.0, 0, 0, 0])
            rpy_ref = np.where(np.isfinite(scored.quat_ref[:, :1]), np.degrees(quat_to_euler_rpy(ref)), np.nan)
            axes[axis].plot(r.t_s, rpy_ref[:, axis], "k", lw=0.7, alpha=0.7, label="reference")
        axes[axis].set_ylabel(f"{name} (°)")
    axes[0].legend(fontsize=8, loc="upper right")
    if scored is not None:
        for name, err in scored.errors_deg.items():
            axes[3].plot(r.t_s, err, lw=0.7, label=f"{name}: {scored.attitude[name + '_deg']:.3f}° RMS")
        axes[3].legend(fontsize=8, loc="upper left")
        axes[3].set_ylabel("error (°)")
    else:
        why = "nothing scored (see the table)" if not_scored else "no reference: give --reference LOG"
        axes[3].text(0.5, 0.5, why, ha="center", va="center", transform=axes[3].transAxes)
    axes[0].set_title("attitude" + ("" if scored is None else f" (heading aligned at the first scored row by "
                                                               f"{scored.heading_offset_deg:.2f}°)"))
    axes[-1].set_xlabel("s since the first sample")
    return _save(fig, out / "attitude.png")


def plot_position(out: Path, r: Recording, scored) -> str:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    pos = np.asarray(r.extras.get("position_out_m", np.full((r.n_samples, 3), np.nan)), float)
    label = "run"
    if scored is not None and scored.pos_ref_m is not None:
        ax.plot(scored.pos_ref_m[:, 0], scored.pos_ref_m[:, 1], "k", lw=1.2, label="reference")
        if scored.pos_aligned_m is not None:
            pos, label = scored.pos_aligned_m, "run (turned and moved as the attitude is aligned)"
    shown = np.isfinite(pos).all(axis=1)
    if shown.any():
        ax.plot(pos[shown, 0], pos[shown, 1], lw=0.9, label=label)
    else:
        ax.text(0.5, 0.5, "the run sent no position", ha="center", va="center", transform=ax.transAxes)
    ax.set(xlabel="x (m)", ylabel="y (m)", title="position (world frame)", aspect="equal")
    ax.legend(fontsize=8)
    return _save(fig, out / "position.png")


def plot_health(out: Path, run: RunLog) -> str:
    plt = _pyplot()
    r = run.recording
    fig, axes = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    if run.health_over_time:
        t = np.array([h[0] for h in run.health_over_time])
        modes = sorted({h[1] for h in run.health_over_time})
        axes[0].step(t, [modes.index(h[1]) for h in run.health_over_time], where="post")
        axes[0].set_yticks(range(len(modes)), modes)
        faults = sorted({k for _, _, c in run.health_over_time for k, v in c.items() if v and k in _FAULT_NAMES})
        for name in faults:
            axes[1].step(t, [c.get(name, 0) for _, _, c in run.health_over_time], where="post", label=name)
        if faults:
            axes[1].legend(fontsize=8, loc="upper left")
        else:
            axes[1].text(0.5, 0.5, "no fault", ha="center", va="center", transform=axes[1].transAxes)
        axes[1].set_ylabel("faults so far")
    else:
        for key in ("fallback", "filled_or_catch_up"):
            flags = np.asarray(r.extras.get(key, np.zeros(r.n_samples)), bool)
            axes[0].plot(r.t_s, np.cumsum(flags), label=f"{key} rows so far")
        axes[0].legend(fontsize=8)
        axes[1].text(0.5, 0.5, run.health_from, ha="center", va="center", transform=axes[1].transAxes)
    axes[0].set_title(f"health over time ({run.health_from})")
    axes[0].set_ylabel("mode")
    axes[-1].set_xlabel("s since the first sample")
    return _save(fig, out / "health.png")


def plot_latency(out: Path, r: Recording, deadline_s: float | None) -> str:
    plt = _pyplot()
    sent = np.asarray(r.extras.get("sent", np.ones(r.n_samples)), bool)
    latency_us = np.asarray(r.extras.get("latency_s", np.full(r.n_samples, -1.0)), float) * 1e6
    measured = latency_us[sent & (latency_us >= 0)]
    fig, ax = plt.subplots(figsize=(10, 3.2))
    if measured.size:
        ax.hist(measured, bins=np.geomspace(max(measured.min(), 1.0), max(measured.max(), 2.0) * 1.01, 60))
        ax.set_xscale("log")
    if deadline_s is not None:
        ax.axvline(deadline_s * 1e6, color="r", lw=1, label=f"deadline {deadline_s * 1e6:.0f} µs")
        ax.legend(fontsize=8)
    ax.set(xlabel="latency, frame read → output sent (µs)", ylabel="outputs", title="latency")
    return _save(fig, out / "latency.png")


# ---- the page ------------------------------------------------------------------------------------------------


def _model_facts(model: str | None) -> dict[str, Any]:
    if not model:
        return {"directory": "not named in the run's recording"}
    path = Path(model)
    manifest = path / "manifest.json"
    if not manifest.is_file():
        return {"directory": model, "note": "not on this machine: the model's manifest cannot be shown"}
    data = json.loads(manifest.read_text())
    facts = {"directory": model, "name": data.get("name"), "model_kind": data.get("model_kind"),
             "sample_rate_hz": data.get("sample_rate_hz"), "pipeline": (data.get("pipeline") or {}).get("name")}
    card = path / "README.md"
    ships = next((line for line in card.read_text().splitlines() if line.startswith("**Ships**")), None) if card.is_file() else None
    if ships:
        facts["ships (its card)"] = ships.replace("**Ships** ", "").replace("`", "")
    return {k: v for k, v in facts.items() if v is not None}


def _table(rows: list[tuple[str, Any]]) -> str:
    return "<table>" + "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>"
                               for k, v in rows) + "</table>"


def _number_rows(summary: dict[str, Any]) -> str:
    if "attitude_not_scored" in summary:
        return f"<p>Nothing scored: {html.escape(summary['attitude_not_scored'])}.</p>"
    if "attitude_deg" not in summary:
        return "<p>No reference was given: <code>imuedge report RUN --reference LOG</code> scores the attitude.</p>"
    a = summary["attitude_deg"]
    cells = "".join(f'<tr><th>{name}</th><td class="error" data-metric="{name}_deg" data-value="{float(a[name + "_deg"])!r}">'
                    f'{a[name + "_deg"]:.3f}°</td></tr>' for name in ("total", "heading", "inclination", "aoe"))
    cells += f"<tr><th>rows scored</th><td>{a['n_samples']}</td></tr>"
    p = summary.get("position_m")
    if p:
        cells += (f'<tr><th>position APE RMSE</th><td class="error" data-metric="ape_rmse_m" data-value="{float(p["rmse"])!r}">'
                  f'{p["rmse"]:.3f} m</td></tr>')
    return f"<table>{cells}</table>"


_STYLE = ("body{font-family:sans-serif;max-width:1050px;margin:1em auto;color:#222}"
          "table{border-collapse:collapse;margin:.5em 0}th,td{border:1px solid #ccc;padding:2px 8px;text-align:left}"
          "section{margin:1.5em 0}img{max-width:100%}pre{background:#f4f4f4;padding:.5em;overflow:auto}")
# after load: each panel says whether its picture decoded (a headless browser's test reads these)
_CHECK = ("<script>window.addEventListener('load',()=>{let ok=0;const imgs=document.querySelectorAll('section img');"
          "imgs.forEach(i=>{const r=i.complete&&i.naturalWidth>0;i.dataset.rendered=r?'yes':'no';if(r)ok++;});"
          "document.getElementById('render-check').textContent=ok+' of '+imgs.length+' pictures shown';});</script>")


def page(summary: dict[str, Any], pictures: dict[str, str], model: dict[str, Any], config: dict | None) -> str:
    import yaml

    s = summary
    latency = s["latency_us"] or {}
    sections = {
        "rates": ("Rates in and out", _table([("rows (samples processed)", s["rows"]), ("outputs sent", s["outputs_sent"]),
                                              ("samples missing between rows", s["samples_missing_between_rows"]),
                                              ("model rate", f"{s['rate_hz']:g} Hz"),
                                              ("duration", f"{s['duration_s']:.1f} s")])),
        "angular_rate": ("Angular rate in and out", ""),
        "attitude": ("Attitude against the reference", _number_rows(s)),
        "position": ("Position", ""),
        "health": ("Health", _table([("final mode", s["final_mode"]), ("fallback rows", s["fallback_rows"]),
                                     ("filled or catch-up rows", s["filled_or_catch_up_rows"]),
                                     *sorted(s["faults"].items())])),
        "latency": ("Latency", _table([("p50 / p99 / max", " / ".join(f"{latency[k]:.0f} µs" for k in ("p50", "p99", "max"))
                                        if latency else "not measured"),
                                       ("deadline", "unknown" if s["deadline_us"] is None else f"{s['deadline_us']:.0f} µs"),
                                       ("deadline misses", s["deadline_misses"])])),
        "model": ("Model directory and config", _table(list(model.items())) + (
            f"<pre>{html.escape(yaml.safe_dump(config, sort_keys=False))}</pre>" if config else
            "<p>The run's recording holds no config (written by an older imuedge).</p>")),
    }
    body = "".join(f'<section class="panel" id="{key}"><h2>{title}</h2>{text}'
                   + (f'<img src="{html.escape(pictures[key])}" alt="{key}">' if key in pictures else "") + "</section>"
                   for key, (title, text) in sections.items())
    title = html.escape(f"imuedge run report: {Path(s['run']).name}")
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{title}</title><style>{_STYLE}</style></head>"
            f"<body><h1>{title}</h1><p id='render-check'>pictures not checked</p>{body}{_CHECK}</body></html>")


def write_report(run_path: str | Path, out_dir: str | Path, reference: str | Path | None = None,
                 offset_samples: int = 0) -> dict[str, Any]:
    """Writes ``report.html``, its PNGs and ``report.json`` into ``out_dir``; returns the summary."""
    from imuedge.train.evaluation.run_scores import NothingToScore, score_run

    run = read_run(run_path)
    r = run.recording
    scored, not_scored = None, None
    if reference is not None:
        try:
            scored = score_run(r, _read_one(Path(reference)), offset_samples)
        except NothingToScore as exc:  # the page is still the run's; it says why nothing was scored
            not_scored = str(exc)
    config = r.meta.get("config")
    deadline_s = deadline_of(config, r.rate_hz)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pictures = {"rates": plot_rates(out, r), "angular_rate": plot_angular_rate(out, r),
                "attitude": plot_attitude(out, r, scored, not_scored), "position": plot_position(out, r, scored),
                "health": plot_health(out, run), "latency": plot_latency(out, r, deadline_s)}
    summary = summarise(run, scored, deadline_s)
    if reference is not None:
        summary["reference"] = str(reference)
    if not_scored:
        summary["attitude_not_scored"] = not_scored
    model = _model_facts(summary["model"])
    (out / "report.html").write_text(page(summary, pictures, model, config))
    (out / "report.json").write_text(json.dumps({**summary, "model_directory": model}, indent=1, allow_nan=True))
    return summary


def format_summary(summary: dict[str, Any], out_dir: str | Path) -> str:
    """The few lines a user reads at the terminal."""
    s = summary
    lines = [f"{Path(out_dir) / 'report.html'}: {s['rows']} rows over {s['duration_s']:.1f} s at {s['rate_hz']:g} Hz, "
             f"{s['outputs_sent']} outputs sent, {s['samples_missing_between_rows']} samples missing, "
             f"final mode {s['final_mode']}"]
    if s.get("latency_us"):
        lat = s["latency_us"]
        lines.append(f"  latency p50 {lat['p50']:.0f} µs, p99 {lat['p99']:.0f} µs, max {lat['max']:.0f} µs; "
                     f"deadline misses {s['deadline_misses']}")
    if "attitude_deg" in s:
        a = s["attitude_deg"]
        lines.append(f"  attitude against {Path(s['reference']).name}: total {a['total_deg']:.3f}°, heading "
                     f"{a['heading_deg']:.3f}°, inclination {a['inclination_deg']:.3f}° over {a['n_samples']} rows")
    if s.get("attitude_not_scored"):
        lines.append(f"  attitude not scored: {s['attitude_not_scored']}")
    if s.get("faults"):
        lines.append("  faults: " + ", ".join(f"{k} {v}" for k, v in sorted(s["faults"].items())))
    return "\n".join(lines)
