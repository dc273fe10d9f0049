"""PNG plots for ``imuedge eval``: orientation error over time, trajectories against truth, error CDFs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imuedge.train.evaluation.metrics import error_cdf


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only; no display on a CI machine or a vehicle computer
    import matplotlib.pyplot as plt

    return plt


def plot_error_over_time(path: Path, t_s: np.ndarray, errors_deg: dict[str, np.ndarray], mask: np.ndarray, title: str) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 4))
    for name, err in errors_deg.items():
        ax.plot(t_s - t_s[0], np.where(mask, err, np.nan), label=name, lw=1)
    ax.set(xlabel="time (s)", ylabel="orientation error (deg)", title=title, yscale="log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_trajectories(path: Path, pos_ref_m: np.ndarray, tracks_m: dict[str, np.ndarray], title: str) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 6))
    for name, p in tracks_m.items():
        ax.plot(p[:, 0], p[:, 1], lw=0.8, alpha=0.8, label=name)
    ax.plot(pos_ref_m[:, 0], pos_ref_m[:, 1], "k-", lw=1.5, label="truth", zorder=10)
    # frame the truth (with margin): a diverging estimate should not shrink the picture to a dot
    lo, hi = np.nanmin(pos_ref_m[:, :2], axis=0), np.nanmax(pos_ref_m[:, :2], axis=0)
    margin = 0.25 * np.max(hi - lo) + 1.0
    ax.set(xlim=(lo[0] - margin, hi[0] + margin), ylim=(lo[1] - margin, hi[1] + margin))
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title, aspect="equal")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_error_cdfs(path: Path, errors_by_recording: dict[str, dict[str, np.ndarray]], masks: dict[str, np.ndarray]) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    methods = next(iter(errors_by_recording.values())).keys()
    for method in methods:
        pooled = np.concatenate([e[method][masks[name]] for name, e in errors_by_recording.items() if method in e])
        x, frac = error_cdf(pooled)
        ax.plot(x, frac, label=method)
    ax.set(xlabel="orientation error (deg)", ylabel="fraction of samples", xscale="log", title="error CDF, all test recordings")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
