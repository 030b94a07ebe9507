"""Training data of the online stages: each clip's short windows, and the runs cut from them.

Training computes the short windows of every clip once (:func:`training_clips`); the inner
calibrations refit the stages on many subsets of them, so window vectors and stage-2 rows
are cached by the identity of the window or clip they come from (``cache`` dicts), and
the batch stage 2's run features by the content of the run's frames
(:func:`share_frame_features`), since the held-out streams' runs recur across candidates.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from mhstp_ros.core.skeleton import Sample, SkeletonSequence
from mhstp_ros.core.streaming import ShortWindow
from mhstp_ros.errors import ConfigError
from mhstp_ros.online.action_points import stream_crops
from mhstp_ros.online.windows import WindowStage

__all__ = ['CONTEXT_S', 'FINAL_NEUTRAL', 'TrainingClip', 'TrainingRuns', 'array_digest',
           'cached_vector', 'share_frame_features', 'training_clips', 'training_runs',
           'training_sequences', 'unshare_frame_features']

#: Seconds of stream kept each side of a sample cut from a continuous recording.
CONTEXT_S = 1.0
#: ``cache`` key ``(FINAL_NEUTRAL, n_edge)``: the final model's neutral SVM for that
#: ``n_edge``, fitted on every training clip before the fold workers fork
#: (:func:`mhstp_ros.online.segmentation_folds.prefill`); only the final fit reads it.
FINAL_NEUTRAL = 'final neutral'


@dataclass
class TrainingClip:
    """One training sample with its short windows.

    Attributes:
        sample: the sample.
        sequence: the frames windowed: the clip, or a stream sample's interval with
            :data:`CONTEXT_S` of context each side.
        windows: its short windows; bounds: (n, 2) frame index ``[start, stop)`` of each.
        interval: ``(start_s, end_s)`` of a stream sample (open ends infinite), else None.
    """

    sample: Sample
    sequence: SkeletonSequence
    windows: list[ShortWindow]
    bounds: np.ndarray
    interval: tuple[float, float] | None


def training_sequences(samples: Sequence[Sample]
                       ) -> list[tuple[SkeletonSequence, tuple[float, float] | None]]:
    """``(frames, interval)`` of each sample: clips whole, stream samples with context.

    A stream sample keeps up to :data:`CONTEXT_S` each side of its interval, never reaching
    into another instance of its recording (:func:`.action_points.stream_crops`).
    """
    out = []
    for s, crop in zip(samples, stream_crops(samples, CONTEXT_S), strict=True):
        if crop is None:
            out.append((s.skeleton, None))
        else:
            a = -np.inf if s.start_s is None else s.start_s
            b = np.inf if s.end_s is None else s.end_s
            out.append((s.skeleton.crop(*crop), (a, b)))
    return out


def training_clips(windows: WindowStage, samples: Sequence[Sample],
                   sequences: Sequence[tuple[SkeletonSequence, tuple[float, float] | None]], *,
                   need_intervals: bool = False,
                   step: Callable[[], None] | None = None) -> tuple[list[TrainingClip], int]:
    """Short windows of every training sequence; samples without a window are left out.

    ``need_intervals``: every sample must come with an interval (ground-truth labels).
    ``step``: called after each sample (progress display).

    Returns:
        ``(clips, n_rejected_frames)``.
    """
    engine = windows.new_engine()
    clips, n_rejected = [], 0
    for (seq, interval), s in zip(sequences, samples, strict=True):
        wins, bounds, rej = windows.sample_windows(seq.times, seq.positions, engine)
        n_rejected += rej
        if step is not None:
            step()
        if not wins:
            continue
        if need_intervals and interval is None:
            raise ConfigError('segmentation.labels=ground-truth needs samples with '
                              'start_s/end_s (a skeleton-csv stream); use auto or motion')
        clips.append(TrainingClip(s, seq, wins, bounds, interval))
    if not clips:
        raise ConfigError('no training sample produced a short MH-STP window')
    return clips, n_rejected


def cached_vector(windows: WindowStage, w: ShortWindow, cache: dict) -> np.ndarray:
    """:meth:`WindowStage.vector` of ``w``, computed once per window and ``cache``."""
    key = ('vec', id(w))
    if key not in cache:
        cache[key] = windows.vector(w.raw)
    return cache[key]


def array_digest(*arrays: np.ndarray | None) -> bytes:
    """16-byte digest of arrays' dtypes, shapes and values (``None`` counts as a value).

    A memo key by content: equal arrays give equal digests whatever object holds them.
    """
    h = hashlib.blake2b(digest_size=16)
    for a in arrays:
        if a is None:
            h.update(b'None;')
            continue
        a = np.ascontiguousarray(a)
        h.update(f'{a.dtype.str}{a.shape};'.encode())
        h.update(a.tobytes())
    return h.digest()


def share_frame_features(stage2: object, cache: dict) -> None:
    """Memoise a batch stage 2's run features (``vector``) in ``cache`` by frame content.

    The batch stage 2's featurizer is not learned (the window stage's bone lengths, the
    configured views), so a run's features depend only on its frames: every model refitted
    on the same window stage computes the same row and can share it. Sets an instance
    attribute that shadows the method; :func:`unshare_frame_features` removes it.
    Stage 2s without a ``positions`` feature (the superposed one) are left alone.
    """
    if getattr(getattr(stage2, 'config', None), 'features', None) != 'batch':
        return
    compute = type(stage2).vector.__get__(stage2)

    def vector(positions: np.ndarray) -> np.ndarray:
        key = ('s2frames', array_digest(positions))
        if key not in cache:
            cache[key] = compute(positions)
        return cache[key]

    stage2.vector = vector


def unshare_frame_features(stage2: object) -> None:
    """Undo :func:`share_frame_features` (the model computes its own features again)."""
    stage2.__dict__.pop('vector', None)


@dataclass
class TrainingRuns:
    """The action runs of the training clips under one set of neutral labels.

    A clip's run is its non-neutral windows (neutral-class clips have none).

    Attributes:
        vecs: (W, D) vectors of every training window, clips in order; neutral: (W,) labels.
        windows: the W windows themselves.
        index: per run, the indices of its windows into ``vecs``.
        labels, subjects: per run, the clip's label and subject.
        clips: per run, the index of its clip in the training clips.
        spans: per run, the first and last window index of its clip.
    """

    vecs: np.ndarray
    neutral: np.ndarray
    windows: list[ShortWindow]
    index: list[np.ndarray]
    labels: list[str]
    subjects: list[str]
    clips: list[int]
    spans: list[tuple[int, int]]

    @property
    def flat(self) -> np.ndarray:
        """Indices of every run window, runs in order."""
        return np.concatenate(self.index) if self.index else np.zeros(0, dtype=np.intp)

    @property
    def lengths(self) -> np.ndarray:
        """(n_runs,) windows per run."""
        return np.array([len(ix) for ix in self.index])


def training_runs(clips: Sequence[TrainingClip], vecs: np.ndarray, neutral: np.ndarray,
                  neutral_classes: Sequence[str]) -> TrainingRuns:
    """Cut the runs of ``clips`` given every window's vector and neutral label."""
    index, labels, subjects, src, spans, offset = [], [], [], [], [], 0
    for k, clip in enumerate(clips):
        n = len(clip.windows)
        idx = offset + np.flatnonzero(~neutral[offset:offset + n])
        if clip.sample.label not in neutral_classes and idx.size:
            index.append(idx)
            labels.append(clip.sample.label)
            subjects.append(str(clip.sample.subject))
            src.append(k)
            spans.append((offset, offset + n - 1))
        offset += n
    wins = [w for clip in clips for w in clip.windows]
    return TrainingRuns(vecs, neutral, wins, index, labels, subjects, src, spans)
