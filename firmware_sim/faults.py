"""Fault injection for the simulated IMU/DVL node: what a real bus and a real sensor do to frames.

Each fault is drawn per sample (or per frame) with its own probability from one seeded generator,
so a run is reproducible. ``--faults drop=0.01,duplicate=0.005,silence_at_s=30,silence_s=1``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from imuedge.core.errors import ConfigError


@dataclass
class FaultConfig:
    drop: float = 0.0  # probability a frame is not sent
    corrupt: float = 0.0  # probability a frame goes out with a wrong length (CAN) or garbage bytes (serial)
    duplicate: float = 0.0  # probability a sample's frames are sent twice
    reorder: float = 0.0  # probability a sample is sent after the next one
    jitter_ms: float = 0.0  # uniform extra delay before a sample, up to this
    burst: float = 0.0  # probability a burst of lost samples starts
    burst_samples: int = 20
    stuck: float = 0.0  # probability the sensor repeats its last value for stuck_samples samples
    stuck_samples: int = 50
    nan: float = 0.0  # probability a sample carries NaN (serial) / J1939-style "not available"
    missing_accel: float = 0.0  # probability only the gyro half of a sample is sent
    unknown_id: float = 0.0  # probability a stray frame (an unknown CAN id; MAVLink: a second IMU's sample) precedes a sample
    not_updated: float = 0.0  # MAVLink: probability a sample goes out with fields_updated clear (and zeros)
    time_jump_at_s: float = -1.0  # the sensor clock jumps by time_jump_ms here (once; negative: a reset backwards)
    time_jump_ms: float = 0.0
    outlier_at_s: float = -1.0  # one sample here carries a wrong stamp (outlier_ms off) and counter (outlier_counter off)
    outlier_ms: float = 0.0
    outlier_counter: int = 0
    outlier_samples: int = 1  # consecutive samples carrying the outlier
    silence_at_s: float = -1.0  # the node goes silent here (once) for silence_s
    silence_s: float = 0.0
    saturate: float = 0.0  # probability a sample's gyro reads beyond the wire's range
    stall: float = 0.0  # probability the node (or its USB adapter) stalls stall_ms, then sends the backlog at once
    stall_ms: float = 100.0
    garbage: float = 0.0  # probability a malformed line (slcan) or random bytes (serial) go out before a sample
    start_s: float = 0.0  # no fault before this time (keeps the start-up rest clean)
    end_s: float = float("inf")  # no drawn fault after this time
    seed: int = 0

    @classmethod
    def parse(cls, text: str | None) -> FaultConfig:
        """``key=value,key=value`` (the CLI's --faults)."""
        if not text:
            return cls()
        fields = {f.name: f.type for f in dataclasses.fields(cls)}
        values = {}
        for item in text.split(","):
            key, _, value = item.partition("=")
            key = key.strip()
            if key not in fields:
                raise ConfigError(f"--faults: unknown fault {key!r}; known: {sorted(fields)}")
            try:
                values[key] = int(value) if fields[key] in (int, "int") else float(value)
            except ValueError:
                raise ConfigError(f"--faults: {key}={value!r} is not a number") from None
        return cls(**values)


class FaultInjector:
    def __init__(self, cfg: FaultConfig):
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        self.runs_left = {"burst": 0, "stuck": 0}
        self.injected = {name: 0 for name in ("drop", "corrupt", "duplicate", "reorder", "burst", "stuck", "nan",
                                              "missing_accel", "unknown_id", "time_jump", "silence", "saturate", "stall",
                                              "garbage", "not_updated", "outlier")}
        self.active = False  # set per sample: t ≥ start_s
        self._jumped = self._silenced = False

    def chance(self, probability: float, name: str) -> bool:
        if self.active and probability > 0 and self.rng.random() < probability:
            self.injected[name] += 1
            return True
        return False

    def lose_sample(self) -> bool:
        """True while a burst of lost samples runs (and when one starts)."""
        return self._run_of("burst", self.cfg.burst, self.cfg.burst_samples)

    def stuck_now(self) -> bool:
        """True while the sensor repeats its last value (and when that starts)."""
        return self._run_of("stuck", self.cfg.stuck, self.cfg.stuck_samples)

    def _run_of(self, name: str, probability: float, samples: int) -> bool:
        """A fault that, once drawn, lasts ``samples`` samples."""
        if self.runs_left[name] > 0:
            self.runs_left[name] -= 1
            return True
        if self.chance(probability, name):
            self.runs_left[name] = samples - 1
            return True
        return False

    def clock_offset_s(self, t_s: float) -> float:
        if self.cfg.time_jump_at_s >= 0 and t_s >= self.cfg.time_jump_at_s:
            if not self._jumped:
                self._jumped = True
                self.injected["time_jump"] += 1
            return self.cfg.time_jump_ms / 1000.0
        return 0.0

    def outlier_now(self, t_s: float) -> tuple[float, int]:
        """(stamp offset s, counter offset) for the ``outlier_samples`` samples from outlier_at_s; (0, 0) for every other."""
        if self.injected["outlier"] < self.cfg.outlier_samples and self.cfg.outlier_at_s >= 0 and t_s >= self.cfg.outlier_at_s:
            self.injected["outlier"] += 1
            return self.cfg.outlier_ms / 1000.0, self.cfg.outlier_counter
        return 0.0, 0

    def silence_now(self, t_s: float) -> float:
        """Seconds to stay silent before this sample (once, at silence_at_s)."""
        if not self._silenced and self.cfg.silence_at_s >= 0 and t_s >= self.cfg.silence_at_s:
            self._silenced = True
            self.injected["silence"] += 1
            return self.cfg.silence_s
        return 0.0
