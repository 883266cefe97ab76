"""Seeded link impairment: loss, latency ± jitter, duplication and reordering of packets.

Used by ``sitl-fleet --loss/--latency/--jitter/--duplicate/--reorder`` on every vehicle
link, in both directions. Delays are given in the vehicles' time (sim seconds) and scaled
to wall time with ``time_scale`` (1/speedup), so a fleet at ``--speedup 20`` sees the same
network as one at 1. Every decision comes from one ``random.Random(seed)``, so a run
repeats exactly for the same packet sequence.
"""
from __future__ import annotations

import asyncio
import math
import random
from collections.abc import Callable
from dataclasses import dataclass

from protocol.defaults import DEFAULT_REORDER_HOLD_S


@dataclass(frozen=True, kw_only=True)
class ImpairmentConfig:
    """Probabilities in [0, 1]; latency and jitter in sim seconds (delay = latency ± U(jitter))."""

    loss: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_hold_s: float = DEFAULT_REORDER_HOLD_S
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
        for name in ("latency_s", "jitter_s", "reorder_hold_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a non-negative number of seconds, got {value!r}")

    @property
    def active(self) -> bool:
        return any((self.loss, self.latency_s, self.jitter_s, self.duplicate, self.reorder))


class Impairment:
    """Applies one :class:`ImpairmentConfig` to a stream of packets (one direction of a link)."""

    def __init__(self, config: ImpairmentConfig, *, seed: int | None = None, time_scale: float = 1.0) -> None:
        if not (math.isfinite(time_scale) and time_scale > 0):
            raise ValueError(f"time_scale must be positive, got {time_scale!r}")
        self.config = config
        self.time_scale = time_scale
        self._rng = random.Random(config.seed if seed is None else seed)
        self.dropped = 0
        self.duplicated = 0
        self.reordered = 0

    def process(self, packet: bytes, deliver: Callable[[bytes], None]) -> None:
        """Drop, delay, duplicate or hold back ``packet``; ``deliver`` gets what gets through."""
        cfg, rng = self.config, self._rng
        if rng.random() < cfg.loss:
            self.dropped += 1
            return
        copies = 1
        if rng.random() < cfg.duplicate:
            copies = 2
            self.duplicated += 1
        for _ in range(copies):
            delay_s = max(0.0, cfg.latency_s + rng.uniform(-cfg.jitter_s, cfg.jitter_s))
            if rng.random() < cfg.reorder:
                delay_s += cfg.reorder_hold_s
                self.reordered += 1
            if delay_s == 0.0:
                deliver(packet)
            else:
                asyncio.get_running_loop().call_later(delay_s * self.time_scale, deliver, packet)
