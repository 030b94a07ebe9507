"""Training repetitions from action points, and which stream frames a training sample keeps.

A dataset annotated with *action points* (skeleton-csv ``start_s = end_s``, e.g. MSRC-12)
says when each repetition is complete enough to be recognised, not where it starts or
ends. The online model trains on intervals (the neutral SVM, the action graph and stage 2
all need the frames of an action), so :func:`repetition_samples` estimates each
repetition's extent from its point (:class:`~mhstp_ros.online.config.PointsConfig`):

* it starts ``lead_s`` before its point, but never before the previous repetition of the
  same recording ends nor before the recording's first tracked frame; ``lead_s = inf``
  starts it where the previous one ends (the first one: the recording's median point
  spacing before its point, or :data:`FIRST_LEAD_S` with a single point);
* it ends ``tail_s`` after its point, but never after the next point.

The repetition keeps its point (``Sample.point_s``) so the inner calibration scores
decisions against the point, as the evaluation does. Time between the estimated extents
(typically the return from one repetition and the preparation of the next) is trained as
neutral, as time outside every interval of an interval-annotated stream is.

:func:`stream_crops` gives the frames a stream sample is trained (and cut-clip evaluated)
with: its interval plus up to ``context_s`` each side, never reaching into another
annotated instance of the same recording (in a stream of back-to-back actions, the context
would otherwise train the neighbour's first second as neutral).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from mhstp_ros.core.skeleton import Sample

__all__ = ['FIRST_LEAD_S', 'is_point_sample', 'recording_key', 'repetition_samples',
           'stream_crops']

#: Lead of a recording's first repetition with ``lead_s = inf`` and a single point (s).
FIRST_LEAD_S = 2.0


def is_point_sample(s: Sample) -> bool:
    """Whether ``s`` is an unconverted action point (``start_s == end_s``)."""
    return s.start_s is not None and s.start_s == s.end_s


def recording_key(s: Sample) -> tuple[str, int]:
    """Samples with the same key are instances in one body's recording."""
    return s.sequence_id, int(s.skeleton.body)


def _tracked_span(s: Sample) -> tuple[float, float]:
    ok = np.isfinite(s.skeleton.positions).all(axis=2).any(axis=1)
    t = s.skeleton.times[ok] if ok.any() else s.skeleton.times
    return float(t[0]), float(t[-1])


def repetition_samples(samples: Sequence[Sample], lead_s: float, tail_s: float
                       ) -> list[Sample]:
    """``samples`` with every action point replaced by its estimated repetition.

    See the module docstring for the rule. Other samples are returned unchanged; the order
    is kept. A repetition whose estimated extent is empty (points closer together than a
    frame) keeps a zero-length extent at its point.
    """
    out = list(samples)
    groups: dict[tuple[str, int], list[int]] = {}
    for i, s in enumerate(samples):
        if is_point_sample(s):
            groups.setdefault(recording_key(s), []).append(i)
    for idx in groups.values():
        idx = sorted(idx, key=lambda i: samples[i].start_s)
        points = np.array([samples[i].start_s for i in idx], dtype=np.float64)
        first_s, last_s = _tracked_span(samples[idx[0]])
        spacing = float(np.median(np.diff(points))) if len(points) > 1 else FIRST_LEAD_S
        prev_end = first_s
        for k, i in enumerate(idx):
            p = float(points[k])
            nxt = float(points[k + 1]) if k + 1 < len(points) else last_s
            end = max(p, min(p + tail_s, nxt))
            if math.isinf(lead_s):
                start = prev_end if k else p - spacing
            else:
                start = p - lead_s
            start = min(p, max(start, prev_end, first_s))
            out[i] = dataclasses.replace(samples[i], start_s=start, end_s=end, point_s=p)
            prev_end = end
    return out


def stream_crops(samples: Sequence[Sample], context_s: float
                 ) -> list[tuple[float, float] | None]:
    """Per sample, the ``(from, to)`` seconds it is trained with (``None``: the whole clip).

    A stream sample (``start_s``/``end_s`` set, open ends infinite) keeps ``context_s``
    each side of its interval, cut where another instance of the same recording begins or
    ends.
    """
    out: list[tuple[float, float] | None] = [None] * len(samples)
    groups: dict[tuple[str, int], list[int]] = {}
    for i, s in enumerate(samples):
        if s.start_s is not None or s.end_s is not None:
            groups.setdefault(recording_key(s), []).append(i)
    for idx in groups.values():
        spans = [(-math.inf if samples[i].start_s is None else float(samples[i].start_s),
                  math.inf if samples[i].end_s is None else float(samples[i].end_s))
                 for i in idx]
        for k, (i, (a, b)) in enumerate(zip(idx, spans, strict=True)):
            lo, hi = a - context_s, b + context_s
            for a2, b2 in spans[:k] + spans[k + 1:]:
                if b2 <= a:          # an instance before this one
                    lo = max(lo, b2)
                elif a2 >= b:        # an instance after this one
                    hi = min(hi, a2)
            out[i] = (lo, hi)
    return out
