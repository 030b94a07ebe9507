"""Continuous streams built from pre-cut clips, and matching decisions to true instances.

Training calibrates segmentation and routing on such streams, and the evaluation measures on
them, so both live below either user.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mhstp_ros.core.skeleton import Sample, SkeletonSequence
from mhstp_ros.errors import ConfigError
from mhstp_ros.online.decision import Decision

__all__ = ['POINT_WINDOW_S', 'Stream', 'concatenate_samples', 'is_point', 'match_action_points',
           'match_decisions', 'match_instances', 'parse_gap', 'recording_stream']

#: An action point is matched by a decision at most this far from it (s).
POINT_WINDOW_S = 2.0


# ----------------------------------------------------------------------------- streams
@dataclass
class Stream:
    """One continuous test stream of one body with its true action instances."""

    name: str
    sequence: SkeletonSequence
    truth: list[tuple[str, float, float]]


def parse_gap(text: str | float) -> float | tuple[float, float]:
    """A gap setting: seconds (``'1'``, ``1.0``) or a random range ``'LO:HI'`` (``'0:2'``)."""
    try:
        if isinstance(text, str) and ':' in text:
            lo, hi = (float(v) for v in text.split(':', 1))
            if not (0 <= lo <= hi and math.isfinite(hi)):
                raise ValueError
            return lo, hi
        value = float(text)
        if not (value >= 0 and math.isfinite(value)):
            raise ValueError
        return value
    except ValueError:
        raise ConfigError(f'gap {text!r} is not seconds >= 0 or a range LO:HI with '
                          '0 <= LO <= HI') from None


def concatenate_samples(samples: Sequence[Sample], *,
                        gap_s: float | tuple[float, float] = 1.0, fps: float = 30.0,
                        name: str = 'stream', rng: np.random.Generator | None = None) -> Stream:
    """Samples one after the other with ``gap_s`` of neutral pose between them.

    The gap holds the previous sample's last valid frame for the first 40 % of the gap,
    moves linearly to the next sample's first valid frame over the middle 20 % and holds that
    for the rest (clips of KARD / UTD-MHAD start and end at rest). ``gap_s = 0``: the next
    sample starts one frame after the last (no transition is made up); ``(lo, hi)``: each
    gap is drawn uniformly from that range with ``rng``. Each sample keeps its own frame
    timing; the true instance is the sample's whole clip.
    """
    if isinstance(gap_s, tuple) and rng is None:
        raise ConfigError('random gaps need an rng')
    times, pos, truth = [], [], []
    t = 0.0
    dt = 1.0 / fps
    prev_last = None
    for s in samples:
        seq = s.segment()
        ok = np.isfinite(seq.positions).all(axis=2).any(axis=1)
        if not ok.any():
            continue
        p = seq.positions[ok]
        ts = seq.times[ok] - seq.times[ok][0]
        gap = float(rng.uniform(*gap_s)) if isinstance(gap_s, tuple) else float(gap_s)
        n_gap = int(round(gap * fps))
        if prev_last is not None and n_gap > 0:
            a = np.clip((np.arange(1, n_gap + 1) / n_gap - 0.4) / 0.2, 0.0, 1.0)
            hold = (1 - a)[:, None, None] * prev_last[None] + a[:, None, None] * p[0][None]
            hold = np.where(np.isfinite(hold), hold, np.where(a[:, None, None] < 0.5,
                                                              prev_last[None], p[0][None]))
            times.append(t + dt * np.arange(1, n_gap + 1))
            pos.append(hold)
            t = times[-1][-1]
        start = t + dt if times else 0.0
        times.append(start + ts)
        pos.append(p)
        truth.append((s.label, float(start), float(start + ts[-1])))
        t = times[-1][-1]
        prev_last = p[-1]
    if not times:
        raise ConfigError(f'{name}: no sample with a valid frame to build a stream from')
    return Stream(name, SkeletonSequence(np.concatenate(times), np.concatenate(pos)), truth)


def recording_stream(samples: Sequence[Sample], name: str = '') -> Stream:
    """The whole recording of stream samples of one body, with their true instances.

    ``samples`` are instances of one recording (the same ``sequence_id`` and body): each
    sample's ``skeleton`` is that body's whole recording. An action point, or a repetition
    estimated from one (``point_s``), is the instance ``(label, point, point)``; an
    interval ``(label, start_s, end_s)`` with open ends at the recording's ends.
    """
    seq = samples[0].skeleton
    truth = []
    for s in samples:
        if s.point_s is not None:
            truth.append((s.label, float(s.point_s), float(s.point_s)))
        else:
            truth.append((s.label,
                          float(seq.times[0] if s.start_s is None else s.start_s),
                          float(seq.times[-1] if s.end_s is None else s.end_s)))
    return Stream(name or samples[0].sequence_id, seq, sorted(truth, key=lambda x: x[1]))


def is_point(instance: tuple[str, float, float]) -> bool:
    """Whether a true instance ``(label, start, end)`` is an action point (start = end)."""
    return instance[1] == instance[2]


def match_action_points(decisions: Sequence[Decision], points: Sequence[tuple[str, float, float]],
                        tolerance_s: float) -> tuple[list[tuple[int, int, float]], list[int],
                                                     list[int]]:
    """One-to-one matching of decisions to action points (Nowozin & Shotton 2012).

    A decision matches a point of the same label when it is decided within ``tolerance_s``
    of it; pairs are taken closest first. Returns ``(matches, unmatched_decisions,
    unmatched_points)``, matches as ``(decision index, point index, t_decided - point)``.
    """
    pairs = sorted((abs(d.t_decided - pt[1]), i, j)
                   for i, d in enumerate(decisions) for j, pt in enumerate(points)
                   if d.label == pt[0] and abs(d.t_decided - pt[1]) <= tolerance_s)
    used_d, used_p, matches = set(), set(), []
    for _, i, j in pairs:
        if i in used_d or j in used_p:
            continue
        used_d.add(i)
        used_p.add(j)
        matches.append((i, j, float(decisions[i].t_decided - points[j][1])))
    matches.sort()
    return (matches, [i for i in range(len(decisions)) if i not in used_d],
            [j for j in range(len(points)) if j not in used_p])


def match_instances(decisions: Sequence[Decision], truth: Sequence[tuple[str, float, float]],
                    point_window_s: float = POINT_WINDOW_S
                    ) -> tuple[list[tuple[int, int, float]], list[int], list[int]]:
    """:func:`match_action_points` when every instance is a point, else :func:`match_decisions`.

    Latencies are ``t_decided`` minus the point, or minus the interval's end.
    """
    if truth and all(is_point(t) for t in truth):
        return match_action_points(decisions, truth, point_window_s)
    return match_decisions(decisions, truth)


def match_decisions(decisions: Sequence[Decision], truth: Sequence[tuple[str, float, float]]
                    ) -> tuple[list[tuple[int, int, float]], list[int], list[int]]:
    """Greedy one-to-one matching of decisions to true instances.

    A decision matches an instance with the same label whose span overlaps the decision's
    run span; among several, the one with the largest overlap. Returns ``(matches,
    unmatched_decisions, unmatched_truth)`` with matches as ``(decision index, truth index,
    latency_s)``, latency = ``t_decided - true end``.
    """
    used = set()
    matches, false_pos = [], []
    for i, d in enumerate(decisions):
        best, best_ov = None, 0.0
        for j, (lab, a, b) in enumerate(truth):
            if j in used or lab != d.label:
                continue
            ov = min(b, d.t_end) - max(a, d.t_start)
            if ov >= 0 and (best is None or ov > best_ov):
                best, best_ov = j, ov
        if best is None:
            false_pos.append(i)
        else:
            used.add(best)
            matches.append((i, best, float(d.t_decided - truth[best][2])))
    missed = [j for j in range(len(truth)) if j not in used]
    return matches, false_pos, missed
