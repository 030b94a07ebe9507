"""How the fall rule does: false alarms on real clips, detection of SYNTHETIC falls.

No real dataset here holds a fall, so the rule (:mod:`mhstp_ros.online.falls`) is judged
two ways: every real clip is a non-fall, and any alert on one is a false alarm (counted
per class: sitting down, bending, picking up and squatting are the classes that come close);
the SYNTHETIC falls of :mod:`mhstp_ros.io.datasets.synthetic_falls` (several kinds and
people) must each raise one alert, and the time from reaching the floor to the alert is
the detection latency.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mhstp_ros.core.skeleton import Sample
from mhstp_ros.io.datasets.synthetic_falls import KINDS, fall_scene
from mhstp_ros.online.falls import FallConfig, FallEvent, detect_falls, posture

__all__ = ['ClassAlarms', 'SyntheticFalls', 'false_alarms', 'synthetic_falls']


@dataclass
class ClassAlarms:
    """False alarms of one class: clips, clips not judged (no feet), alerts by kind."""

    label: str
    clips: int = 0
    not_judged: int = 0
    alarms: Counter = field(default_factory=Counter)
    examples: list[str] = field(default_factory=list)

    @property
    def n_alarms(self) -> int:
        """Alerts on this class's clips, all kinds."""
        return sum(self.alarms.values())


def false_alarms(samples: Sequence[Sample], config: FallConfig | None = None
                 ) -> dict[str, ClassAlarms]:
    """Per class of ``samples`` (real recordings, none a fall): the rule's alerts on them.

    Each recording's body is replayed once, whole, under its first sample's label (a
    continuous recording such as MSRC-12's holds many samples of one gesture).
    """
    out: dict[str, ClassAlarms] = {}
    seen: set[tuple[str, int | None]] = set()
    for s in samples:
        key = (s.sequence_id, getattr(s.skeleton, 'body', None))
        if key in seen:
            continue
        seen.add(key)
        row = out.setdefault(s.label, ClassAlarms(s.label))
        row.clips += 1
        seq = s.skeleton
        if not _judged(seq.positions):
            row.not_judged += 1
            continue
        for e in detect_falls(seq.times, seq.positions, config):
            row.alarms[e.kind] += 1
            if len(row.examples) < 3:
                row.examples.append(f'{s.sequence_id}@{e.t_detected:.1f}s ({e.kind})')
    return dict(sorted(out.items()))


def _judged(pos: np.ndarray) -> bool:
    """Whether the rule can judge these frames (a foot or ankle and a body length)."""
    p = posture(pos)
    return bool(np.isfinite(p.feet_z).any() and np.isfinite(p.length).any())


@dataclass(frozen=True)
class SyntheticFalls:
    """Detection of the SYNTHETIC falls of one kind: scenes, detected, latencies (s)."""

    kind: str
    scenes: int
    detected: int
    latencies: tuple[float, ...]
    events: tuple[FallEvent, ...]


def synthetic_falls(seeds: int = 10, config: FallConfig | None = None
                    ) -> list[SyntheticFalls]:
    """Every SYNTHETIC fall kind for ``seeds`` people; latency = alert - reaching the floor."""
    out = []
    for kind in KINDS:
        lat, events, detected = [], [], 0
        for seed in range(seeds):
            times, pos, t_floor = fall_scene(kind, seed=seed)
            ev = detect_falls(times, pos, config)
            events += ev
            if ev:
                detected += 1
                lat.append(ev[0].t_detected - t_floor)
        out.append(SyntheticFalls(kind, seeds, detected, tuple(lat), tuple(events)))
    return out
