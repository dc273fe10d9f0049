"""A runtime MCAP read back with the mcap library's own reader and plotted (what a viewer would show; this machine
has no display for Foxglove): the gyro read beside the corrected rate sent, the attitude's yaw, the per-sample
latency and the health mode.

Usage: python scripts/plot_mcap.py RUN.mcap OUT.png
"""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from imuedge.core.mcap_log import read_json_messages  # noqa: E402


def read_topics(path: str) -> dict[str, tuple[np.ndarray, list[dict]]]:
    """topic → (log times ns, messages)."""
    return {t: (np.array([s for s, _ in r], np.int64), [m for _, m in r]) for t, r in read_json_messages(path).items()}


def main() -> None:
    source, out = sys.argv[1], sys.argv[2]
    topics = read_topics(source)
    t0 = topics["/imuedge/sample"][0][0]
    seconds = {t: (stamps - t0) * 1e-9 for t, (stamps, _) in topics.items()}
    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    samples = topics["/imuedge/sample"][1]
    t = seconds["/imuedge/sample"]
    axes[0].plot(t, np.degrees([m["gyr_in"]["z"] for m in samples]), lw=0.6, label="/imuedge/sample gyr_in.z (read)")
    axes[0].plot(t, np.degrees([m["rate_corrected"]["z"] for m in samples]), lw=0.6, label="/imuedge/sample rate_corrected.z (sent)")
    axes[0].set_ylabel("°/s")
    axes[0].legend(loc="upper right", fontsize=8)
    q = np.array([[m["pose"]["orientation"][a] for a in "wxyz"] for m in topics["/imuedge/pose"][1]])
    yaw = np.degrees(np.arctan2(2 * (q[:, 0] * q[:, 3] + q[:, 1] * q[:, 2]), 1 - 2 * (q[:, 2] ** 2 + q[:, 3] ** 2)))
    axes[1].plot(seconds["/imuedge/pose"], yaw, lw=0.8)
    axes[1].set_ylabel("yaw, /imuedge/pose (°)")
    latency = np.array([s["latency_ms"] for s in samples])
    sent = np.array([s["sent"] for s in samples])
    axes[2].plot(t[sent], latency[sent], ".", ms=1)
    axes[2].set_ylabel("latency (ms)")
    health = topics["/imuedge/health"][1]
    modes = sorted({h["mode"] for h in health})
    axes[3].step(seconds["/imuedge/health"], [modes.index(h["mode"]) for h in health], where="post")
    axes[3].set_yticks(range(len(modes)), modes)
    axes[3].set_ylabel("/imuedge/health mode")
    axes[3].set_xlabel("s since the first sample")
    count = sum(len(m) for _, m in topics.values())
    fig.suptitle(f"{source.rsplit('/', 1)[-1]}: {count:,} messages on {len(topics)} channels, read back with mcap")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"{out}: {', '.join(f'{t} {len(m)}' for t, (_, m) in sorted(topics.items()))}")


if __name__ == "__main__":
    main()
