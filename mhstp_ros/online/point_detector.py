"""Action points of repeated gestures from a sliding window (``detector.enabled``).

Repetitions of one gesture performed in a row (MSRC-12) seldom pass a rest pose, so the
neutral-pose runs merge them. This detector follows the usual way of MSRC-12 (Fothergill
et al., CHI 2012: per-frame class scores, a threshold, one point per peak) instead of
cutting runs:

1. after every short window, the last ``history_s`` seconds of motion become one vector
   (:func:`history_vector`): the windows' MH-STPs superposed into ``segments`` time
   segments on a coarse grid, beside the normalised joint trajectory (positions and
   velocities at ``steps`` instants; :mod:`mhstp_ros.features.trajectory` explains why the
   grid alone cannot tell small arm gestures apart);
2. a forest (:mod:`~mhstp_ros.online.point_forest`) scores it: each gesture, or
   ``background``;
3. a point is emitted for the best gesture when its score peaks (it went up to the previous
   window and down at this one) at ``threshold`` or above, unless the last point is closer
   than ``refractory`` times the median spacing of that gesture's training points
   (:class:`PeakPicker`); the decision is taken one window after the peak.

Training windows: a window whose end lies within :data:`POSITIVE_S` of an action point is an
example of that gesture; one farther than :data:`BACKGROUND_S` from every point is
background (other phases of the gesture, rest, other recordings' motion); the ones between
are left out. ``history_s``, ``threshold`` and ``refractory`` are chosen on subject folds of
the training subjects (action-point F1 within :data:`SELECTION_TOLERANCE_S` of held-out
recordings), unless their candidate tuples are empty. :class:`PointTracker` is the live
per-body state; training and selection score windows through the same functions.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mhstp_ros.core import mhstp
from mhstp_ros.core.normalization import Normalization, normalize
from mhstp_ros.core.skeleton import Sample
from mhstp_ros.core.streaming import ShortWindow, superpose_windows
from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.features.trajectory import fill_gaps, sample_at
from mhstp_ros.learn.folds import subject_folds
from mhstp_ros.online.action_points import is_point_sample, recording_key
from mhstp_ros.online.decision import Decision
from mhstp_ros.online.point_forest import (
    check_forest,
    fit_forest,
    forest_arrays,
    forest_proba,
)
from mhstp_ros.online.state import FittedState
from mhstp_ros.online.streams import match_action_points
from mhstp_ros.online.windows import pool_grid

__all__ = ['BACKGROUND', 'BACKGROUND_S', 'POSITIVE_S', 'SELECTION_TOLERANCE_S', 'PeakPicker',
           'PointDetector', 'PointTracker', 'detector_of', 'detector_parts', 'fit_detector',
           'history_vector', 'pick_points']

#: Label of windows far from every action point.
BACKGROUND = '__background__'
#: A training window ending this many seconds around a point (from, to) shows its gesture.
POSITIVE_S = (-0.15, 0.35)
#: A training window ending farther than this from every point is background (s).
BACKGROUND_S = 0.6
#: Inner-fold selection scores points decided within this many seconds of the truth.
SELECTION_TOLERANCE_S = 1.0
#: Weight of the trajectory's velocity half (positions vary by centimetres, velocities more).
VELOCITY_WEIGHT = 0.3
#: Reason of a detector decision.
REASON = 'point'


def history_vector(wins: Sequence[ShortWindow], *, history_s: float, segments: int,
                   steps: int, window_pool: int, grid_pool: int, bone_lengths: np.ndarray,
                   normalization: Normalization) -> np.ndarray:
    """Feature vector of the motion in the last ``history_s`` seconds up to ``wins[-1]``.

    ``wins``: consecutive windows of one body, the last one the current; those that end
    more than ``history_s`` before it are ignored. The MH-STP half superposes their raw
    grids (max-pooled by ``window_pool * grid_pool``) into ``segments`` segments; the
    trajectory half normalises their frames (the short windows' normalisation) and samples
    ``steps`` instants evenly over the history, positions then weighted velocities. Windows
    need their frames (``ShortWindow.positions``).
    """
    t_now = wins[-1].t_end
    recent = [w for w in wins if w.t_end > t_now - history_s]
    raws = np.stack([pool_grid(w.raw, window_pool) for w in recent])
    n_frames = np.array([w.n_frames for w in recent])
    ends = np.maximum((np.arange(1, segments + 1) * len(recent)) // segments, 1)
    grid = np.stack([superpose_windows(raws[:e], n_frames[:e]) for e in ends])
    grid_part = mhstp.scale_values(pool_grid(grid, grid_pool)).ravel()
    if any(w.positions is None for w in recent):
        raise ConfigError('the point detector needs windows with their frames '
                          '(StreamEngine(keep_frames=True))')
    times = np.concatenate([w.times for w in recent])
    pos = np.concatenate([w.positions for w in recent]).astype(np.float64)
    traj = np.zeros(2 * steps * pos.shape[1] * 3)
    if np.isfinite(pos).all(axis=2).any(axis=1).sum() >= 2:
        norm = fill_gaps(normalize(pos, normalization, bone_lengths))
        at = np.interp(np.linspace(t_now - history_s, t_now, steps + 1), times,
                       np.arange(len(times), dtype=np.float64))
        s = sample_at(norm, at)
        vel = VELOCITY_WEIGHT * steps * np.diff(s, axis=0)
        traj = np.concatenate([s[1:].ravel(), vel.ravel()])
    return np.concatenate([grid_part, traj]).astype(np.float32)


class PeakPicker:
    """Causal peak picking over the per-window class scores of one body.

    Args:
        classes: the score columns' labels; :data:`BACKGROUND` never emits.
        threshold: least score of a peak that emits.
        refractory_s: per class, the least time (s) since the body's last point.
    """

    def __init__(self, classes: Sequence[str], threshold: float, refractory_s: Sequence[float]):
        self.classes = list(classes)
        self.threshold = float(threshold)
        self.refractory_s = np.asarray(refractory_s, dtype=np.float64)
        self.mask = np.array([c == BACKGROUND for c in self.classes])
        self.reset()

    def reset(self) -> None:
        """Forget the recent scores and the last point (a gap or a new body)."""
        self.prev: deque[np.ndarray] = deque(maxlen=2)
        self.last_t = -math.inf

    def step(self, t: float, scores: np.ndarray) -> tuple[int, float] | None:
        """Scores of the window ending at ``t``; ``(class index, peak score)`` or ``None``.

        The peak is the previous window's: its best gesture's score is at least
        ``threshold``, at least the one before and above this one's.
        """
        scores = np.where(self.mask, -1.0, np.asarray(scores, dtype=np.float64))
        out = None
        if len(self.prev) == 2:
            before, peak = self.prev
            c = int(np.argmax(peak))
            v = float(peak[c])
            if (v >= self.threshold and v >= before[c] and v > scores[c]
                    and t - self.last_t >= self.refractory_s[c]):
                out = (c, v)
                self.last_t = t
        self.prev.append(scores)
        return out


def pick_points(times: np.ndarray, proba: np.ndarray, classes: Sequence[str],
                threshold: float, refractory_s: Sequence[float], history_s: float,
                body: int = 0) -> list[Decision]:
    """The decisions :class:`PeakPicker` takes over one recording's window scores."""
    picker = PeakPicker(classes, threshold, refractory_s)
    out = []
    for i, (t, p) in enumerate(zip(times, proba, strict=True)):
        hit = picker.step(float(t), p)
        if hit is not None:
            out.append(_decision(body, classes[hit[0]], hit[1], float(times[i - 1]),
                                 float(t), history_s))
    return out


def _decision(body: int, label: str, score: float, t_peak: float, t: float,
              history_s: float) -> Decision:
    return Decision(body, label, float(score), 2, t_peak - history_s, t_peak, t, math.nan, 0,
                    stage1_label=label, reason=REASON)


@dataclass
class _Recording:
    subject: str
    label: str
    points: np.ndarray
    wins: list[ShortWindow]
    times: np.ndarray


class PointDetector(FittedState):
    """The fitted detector: forest, chosen settings and per-class refractory periods.

    Args:
        config: :class:`~mhstp_ros.online.config.DetectorConfig`.
        window_pool: the short windows' stage-1 pool factor (``windows.pool``).
        random_state: seed of the forest.
    """

    FITTED = ('classes_', 'history_s_', 'threshold_', 'refractory_s_', 'forest_left_',
              'forest_right_', 'forest_feature_', 'forest_threshold_', 'forest_value_',
              'forest_roots_', 'n_features_')
    FITTED_META = ('selection_',)

    def __init__(self, config, window_pool: int = 3, random_state: int = 0):
        self.config = config
        self.window_pool = int(window_pool)
        self.random_state = int(random_state)

    # ------------------------------------------------------------------ features
    def _vector(self, wins: Sequence[ShortWindow], history_s: float, stage) -> np.ndarray:
        c = self.config
        return history_vector(wins, history_s=history_s, segments=int(c.segments),
                              steps=int(c.steps), window_pool=self.window_pool,
                              grid_pool=int(c.grid_pool), bone_lengths=stage.bone_lengths_,
                              normalization=stage.mhstp_config_.normalization)

    def _features(self, rec: _Recording, history_s: float, stage) -> np.ndarray:
        span = history_s + 1.0                   # windows kept: enough for any history
        rows, lo = [], 0
        for i, w in enumerate(rec.wins):
            if w.index == 0:                     # after a tracking gap, as a live tracker
                lo = i
            while rec.wins[lo].t_end <= w.t_end - span:
                lo += 1
            rows.append(self._vector(rec.wins[lo:i + 1], history_s, stage))
        return np.stack(rows)

    @staticmethod
    def _targets(rec: _Recording) -> np.ndarray:
        """Per window: its gesture, :data:`BACKGROUND`, or ``''`` (left out)."""
        if not len(rec.points):
            return np.full(len(rec.times), BACKGROUND, dtype=object)
        dt = rec.times[:, None] - rec.points[None, :]
        near = dt[np.arange(len(dt)), np.abs(dt).argmin(axis=1)]
        out = np.full(len(rec.times), '', dtype=object)
        out[(near >= POSITIVE_S[0]) & (near <= POSITIVE_S[1])] = rec.label
        out[np.abs(near) > BACKGROUND_S] = BACKGROUND
        return out

    # ---------------------------------------------------------------------- fit
    def fit(self, samples: Sequence[Sample], stage, inner_folds: int = 3) -> PointDetector:
        """Fit on the action points of ``samples`` with the fitted window ``stage``.

        A sample's point is its ``point_s`` (an estimated repetition), or its ``start_s``
        when it is an unconverted point (``start_s = end_s``); other samples are ignored.

        Raises:
            ConfigError: no sample with an action point (the detector learns points).
        """
        recs = self._recordings(samples, stage)
        c = self.config
        spacing = {}
        for r in recs:
            if len(r.points) > 1:
                spacing.setdefault(r.label, []).extend(np.diff(r.points).tolist())
        labels = sorted({r.label for r in recs})
        median_spacing = np.array([np.median(spacing[lab]) if lab in spacing else 3.0
                                   for lab in labels])
        histories = tuple(c.history_candidates) or (c.history_s,)
        thresholds = tuple(c.threshold_candidates) or (c.threshold,)
        refractories = tuple(c.refractory_candidates) or (c.refractory,)
        feats = {h: [self._features(r, h, stage) for r in recs] for h in histories}
        targets = [self._targets(r) for r in recs]
        rows: list[dict] = []
        if len(histories) * len(thresholds) * len(refractories) > 1:
            rows = self._select(recs, feats, targets, labels, median_spacing,
                                thresholds, refractories, inner_folds)
            best = max(rows, key=lambda r: (r['f1'], -abs(r['count'] - 1.0)))
            h, thr, ref = best['history_s'], best['threshold'], best['refractory']
        else:
            h, thr, ref = histories[0], thresholds[0], refractories[0]
        clf = self._fit_forest(feats[h], targets, range(len(recs)))
        arrays = forest_arrays(clf)
        for k, v in arrays.items():
            setattr(self, f'forest_{k}_', v)
        self.classes_ = np.array(clf.classes_, dtype=str)
        self.n_features_ = int(feats[h][0].shape[1])
        self.history_s_ = float(h)
        self.threshold_ = float(thr)
        spacing_of = dict(zip(labels, median_spacing, strict=True))
        self.refractory_s_ = np.array([ref * spacing_of.get(lab, 0.0) for lab in self.classes_])
        self.selection_ = {'candidates': rows, 'history_s': float(h), 'threshold': float(thr),
                           'refractory': float(ref), 'recordings': len(recs)}
        return self

    def _recordings(self, samples: Sequence[Sample], stage) -> list[_Recording]:
        groups: dict = {}
        for s in samples:
            if s.point_s is not None or is_point_sample(s):
                groups.setdefault(recording_key(s), []).append(s)
        if not groups:
            raise ConfigError('detector.enabled needs training samples with action points '
                              '(skeleton-csv start_s = end_s, e.g. MSRC-12); none given')
        out = []
        for group in groups.values():
            seq = group[0].skeleton
            wins, _, _ = stage.sample_windows(seq.times, seq.positions)
            if not wins:
                continue
            out.append(_Recording(str(group[0].subject), group[0].label,
                                  np.sort([float(s.start_s if s.point_s is None else s.point_s)
                                           for s in group]), wins,
                                  np.array([w.t_end for w in wins])))
        return out

    def _fit_forest(self, feats, targets, idx):
        X = np.concatenate([feats[i][targets[i] != ''] for i in idx])
        y = np.concatenate([targets[i][targets[i] != ''] for i in idx]).astype(str)
        return fit_forest(X, y, trees=int(self.config.trees), random_state=self.random_state)

    def _select(self, recs, feats, targets, labels, median_spacing, thresholds,
                refractories, inner_folds) -> list[dict]:
        """Inner subject folds: F1 within 1 s and counting of every candidate."""
        folds = [f for f in subject_folds([r.subject for r in recs], inner_folds) if len(f)]
        if len(folds) < 2:
            raise ConfigError('detector candidates need training samples of at least two '
                              'subjects (inner folds)')
        rows = []
        for h, fx in feats.items():
            scored = []                          # (recording, window scores, classes)
            for held in folds:
                fit_idx = np.setdiff1d(np.arange(len(recs)), held)
                clf = self._fit_forest(fx, targets, fit_idx)
                for i in held:
                    scored.append((recs[i], clf.predict_proba(fx[i]), list(clf.classes_)))
            for thr in thresholds:
                for ref in refractories:
                    spacing_of = dict(zip(labels, median_spacing, strict=True))
                    f1, count = _score(scored, thr, ref, spacing_of, h)
                    rows.append({'history_s': float(h), 'threshold': float(thr),
                                 'refractory': float(ref), 'f1': round(f1, 4),
                                 'count': round(count, 4)})
        return rows

    # ------------------------------------------------------------------- decide
    @property
    def fitted(self) -> bool:
        """Whether the detector is fitted or loaded."""
        return hasattr(self, 'classes_')

    @property
    def forest(self) -> dict[str, np.ndarray]:
        """The node table (:func:`~mhstp_ros.online.point_forest.forest_arrays` layout)."""
        return {k: getattr(self, f'forest_{k}_') for k in
                ('left', 'right', 'feature', 'threshold', 'value', 'roots')}

    def proba(self, X: np.ndarray) -> np.ndarray:
        """(n, classes) scores of history vectors (columns: :attr:`classes_`)."""
        return forest_proba(self.forest, X)

    def new_tracker(self, stage) -> PointTracker:
        """Live per-body state reading windows of ``stage`` (the model's window stage)."""
        return PointTracker(self, stage)

    def restore(self, arrays, meta, prefix='', *, path='<model>') -> PointDetector:
        """Set the fitted state (see :class:`FittedState`) and check the forest."""
        super().restore(arrays, meta, prefix, path=path)
        self.classes_ = np.asarray(self.classes_, dtype=str)
        self.refractory_s_ = np.asarray(self.refractory_s_, dtype=np.float64)
        check_forest(self.forest, int(self.n_features_), len(self.classes_),
                     f'{path} ({prefix}forest)')
        if self.refractory_s_.shape != (len(self.classes_),):
            raise ModelError(f'{path}: {prefix}refractory_s_ has shape '
                                  f'{self.refractory_s_.shape}, expected '
                                  f'({len(self.classes_)},)')
        return self


def _score(scored, threshold, refractory, spacing_of, history_s) -> tuple[float, float]:
    """Macro F1 within :data:`SELECTION_TOLERANCE_S` and counting of held-out recordings."""
    tp: dict = {}
    fp: dict = {}
    fn: dict = {}
    got = true = 0
    for rec, proba, classes in scored:
        ref = [refractory * spacing_of.get(c, 0.0) for c in classes]
        decisions = pick_points(rec.times, proba, classes, threshold, ref, history_s)
        truth = [(rec.label, float(p), float(p)) for p in rec.points]
        matches, false_pos, missed = match_action_points(decisions, truth,
                                                         SELECTION_TOLERANCE_S)
        tp[rec.label] = tp.get(rec.label, 0) + len(matches)
        fn[rec.label] = fn.get(rec.label, 0) + len(missed)
        for i in false_pos:
            fp[decisions[i].label] = fp.get(decisions[i].label, 0) + 1
        got += sum(d.label == rec.label for d in decisions)
        true += len(truth)
    f1s = [2 * tp.get(lab, 0) / max(2 * tp.get(lab, 0) + fp.get(lab, 0) + fn.get(lab, 0), 1)
           for lab in set(tp) | set(fn)]
    return float(np.mean(f1s)) if f1s else 0.0, got / max(true, 1)


def detector_of(config) -> PointDetector | None:
    """The unfitted detector of an online model's ``config`` (``None``: ``detector`` off)."""
    if not config.detector.enabled:
        return None
    return PointDetector(config.detector, int(config.windows.pool), config.random_state)


def detector_parts(detector: PointDetector | None) -> list[tuple[str, PointDetector]]:
    """The model-file part of a detector (none without one)."""
    return [] if detector is None else [('detector', detector)]


def fit_detector(detector: PointDetector | None, samples: Sequence[Sample], stage,
                 inner_folds: int, timer) -> None:
    """Fit ``detector`` (if any) as the last training phase, ``detector``, of ``timer``."""
    if detector is not None:
        with timer.phase('detector', 1):
            detector.fit(samples, stage, inner_folds)


class PointTracker:
    """Live detector state of every body: recent windows and a :class:`PeakPicker`."""

    def __init__(self, detector: PointDetector, stage):
        self.detector = detector
        self.stage = stage
        self._bodies: dict[int, tuple[deque, PeakPicker]] = {}

    def _body(self, body: int):
        if body not in self._bodies:
            d = self.detector
            self._bodies[body] = (deque(), PeakPicker(d.classes_, d.threshold_,
                                                      d.refractory_s_))
        return self._bodies[body]

    def push(self, body: int, win: ShortWindow) -> list[Decision]:
        """One window of ``body``; the point it decides, if any.

        A window numbered 0 (the engine restarted the body after a gap) starts its history
        again, as a gap event does.
        """
        if win.index == 0:
            self.reset(body)
        wins, picker = self._body(body)
        wins.append(win)
        d = self.detector
        while wins[0].t_end <= win.t_end - d.history_s_ - 1.0:
            wins.popleft()
        x = d._vector(list(wins), d.history_s_, self.stage)
        hit = picker.step(win.t_end, d.proba(x[None])[0])
        if hit is None:
            return []
        t_peak = wins[-2].t_end if len(wins) > 1 else win.t_end
        return [_decision(body, str(d.classes_[hit[0]]), hit[1], t_peak, win.t_end,
                          d.history_s_)]

    def reset(self, body: int) -> None:
        """A tracking gap: the body's history starts again."""
        self._bodies.pop(body, None)

    forget = reset
