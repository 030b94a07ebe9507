"""Neutral-pose segmentation of a window stream into runs.

:class:`Segmenter` holds the neutral-pose SVM (thesis 4.3.1) and the fitted run rules: how
many edge windows of a training clip are labelled neutral (``n_edge_``), how many neutral
windows end a run (``confirm_windows_``) and the shortest run that is decided
(``min_run_windows_``); :mod:`mhstp_ros.online.calibration` chooses them on inner folds.
With ``split`` on, the parameter of the run split between two actions without rest
(``split_level_``, :mod:`mhstp_ros.online.run_split`) is fitted too: the least neutral score
of a dip (``split_on`` ``neutral``, and ``both``, which also cuts at motion minima of the
configured ``split_speed``) or the fastest speed of a motion minimum (``motion``).
:meth:`Segmenter.new_tracker` makes the live per-body state
(:class:`~mhstp_ros.online.runs.RunTracker`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.learn.neutral import (
    NeutralPoseClassifier,
    auto_labels,
    ground_truth_labels,
    motion_labels,
    window_speeds,
)
from mhstp_ros.online.config import SegmentationConfig
from mhstp_ros.online.run_split import EitherSplitter, MotionSplitter, RunSplitter
from mhstp_ros.online.runs import RunTracker
from mhstp_ros.online.state import FittedState
from mhstp_ros.online.training import TrainingClip

__all__ = ['SPLIT_SETTLE', 'Segmenter']

#: Windows either side a dip must top before it cuts a run (:class:`RunSplitter`): the
#: decision of the part before comes this many windows after the dip.
SPLIT_SETTLE = 2


class Segmenter(FittedState):
    """Neutral-pose SVM and run rules.

    Args:
        config: segmentation settings.
        random_state: seed of the SVM's subsample and grid search.

    Fitted state: ``neutral_`` (:class:`~mhstp_ros.learn.neutral.NeutralPoseClassifier`),
    ``n_edge_``, ``confirm_windows_``, ``min_run_windows_``, ``split_level_`` (``nan``: runs
    are not split; with ``split_on`` ``motion`` a speed in m/s) and ``segmentation_cv_``
    (the calibration report, ``None`` when every value was fixed).
    """

    FITTED = ('n_edge_', 'confirm_windows_', 'min_run_windows_', 'split_level_')
    FITTED_META = ('segmentation_cv_',)
    FITTED_ESTIMATORS = ('neutral_',)

    def __init__(self, config: SegmentationConfig | None = None, *, random_state: int = 0):
        self.config = config or SegmentationConfig()
        self.random_state = random_state

    # ------------------------------------------------------------------- training
    def candidates(self) -> tuple[list[int], list[int], list[int]]:
        """Candidate ``n_edge``, ``confirm_windows`` and ``min_run_windows`` values.

        An empty candidate tuple means the configured value alone; ``n_edge`` is only
        searched with ``auto`` labels (the other label methods do not use it).
        """
        c = self.config
        edge = [int(v) for v in c.n_edge_candidates] if c.labels == 'auto' \
            and c.n_edge_candidates else [int(c.n_edge)]
        confirm = [int(v) for v in c.confirm_candidates] or [int(c.confirm_windows)]
        min_run = [int(v) for v in c.min_run_candidates] or [int(c.min_run_windows)]
        return edge, confirm, min_run

    def needs_calibration(self) -> bool:
        """Whether more than one rule combination is a candidate."""
        return int(np.prod([len(v) for v in self.candidates()])) > 1 \
            or len(self.split_candidates()) > 1

    def configured_rules(self) -> tuple[int, int, int]:
        """``(n_edge, confirm_windows, min_run_windows)`` as configured."""
        c = self.config
        return int(c.n_edge), int(c.confirm_windows), int(c.min_run_windows)

    def training_labels(self, clips: Sequence[TrainingClip], n_edge: int) -> np.ndarray:
        """(W,) neutral label of every training window (clips in order).

        Windows of a stream sample outside its interval are neutral whatever the method.
        """
        c = self.config
        labels = [clip.sample.label for clip in clips]
        outside = [None if clip.interval is None else ground_truth_labels(
            [w.t_start for w in clip.windows], [w.t_end for w in clip.windows],
            [clip.interval]) for clip in clips]
        if c.labels == 'auto':
            return auto_labels([len(clip.windows) for clip in clips], labels, n_edge=n_edge,
                               neutral_classes=c.neutral_classes, outside=outside)
        if c.labels == 'motion':
            speeds = [window_speeds(clip.sequence.times, clip.sequence.positions, clip.bounds)
                      for clip in clips]
            return motion_labels(speeds, labels, neutral_classes=c.neutral_classes)
        # ground truth: every clip has an interval (checked when its windows were built)
        return np.concatenate([out | (lab in c.neutral_classes)
                               for out, lab in zip(outside, labels, strict=True)])

    def fit_neutral(self, vecs: np.ndarray, neutral: np.ndarray) -> Segmenter:
        """Fit the neutral SVM on window vectors ``vecs`` (W, D) and labels ``neutral``."""
        self.neutral_ = self.new_neutral(vecs, neutral)
        return self

    def new_neutral(self, vecs: np.ndarray, neutral: np.ndarray) -> NeutralPoseClassifier:
        """The neutral SVM :meth:`fit_neutral` would fit, without keeping it."""
        c = self.config
        return NeutralPoseClassifier(c.neutral_dim, max_samples=c.neutral_max_samples,
                                     random_state=self.random_state).fit(vecs, neutral)

    def split_candidates(self) -> list[float]:
        """Candidate ``split_level`` values, ``nan`` for no split.

        ``split`` off: no split only; no candidates: ``split_level`` (``split_on``
        ``motion``: ``split_speed``) only; otherwise the candidates and no split, which the
        calibration weighs alike.
        """
        c = self.config
        if not c.split:
            return [math.nan]
        motion = c.split_on == 'motion'     # 'both': the neutral level, split_speed fixed
        candidates = c.split_speed_candidates if motion else c.split_level_candidates
        if not candidates:
            return [float(c.split_speed if motion else c.split_level)]
        return [*(float(v) for v in candidates), math.nan]

    def set_rules(self, rules: tuple[int, int, int], report: dict | None,
                  split_level: float | None = None) -> Segmenter:
        """Fix ``(n_edge, confirm_windows, min_run_windows)``, the split level and the report.

        ``split_level`` ``None``: the configured one (``nan`` when ``split`` is off).
        """
        self.n_edge_, self.confirm_windows_, self.min_run_windows_ = (int(v) for v in rules)
        self.split_level_ = float(self.split_candidates()[0] if split_level is None
                                  else split_level)
        self.segmentation_cv_ = report
        return self

    # --------------------------------------------------------------------- live use
    def check_fitted(self) -> None:
        """Raise :class:`ModelError` unless fitted or loaded."""
        if not hasattr(self, 'neutral_') or not hasattr(self, 'n_edge_'):
            raise ModelError('the segmenter is not fitted (fit or load it first)')

    def neutral_windows(self, vecs: np.ndarray) -> np.ndarray:
        """(n,) bool neutral decision of window vectors (n, D)."""
        return self.neutral_.decision_function(vecs) > 0

    def new_tracker(self, *, context: int = 0, keep_frames: bool = False,
                    confirm_windows: int | None = None, min_run_windows: int | None = None,
                    max_run_windows: int | None = None,
                    split_level: float | None = None) -> RunTracker:
        """Live per-body run state with the fitted rules (arguments override them).

        ``split_level``: ``None`` the fitted one, ``nan`` no split.
        """
        self.check_fitted()
        min_run = int(min_run_windows or self.min_run_windows_)
        level = self.split_level_ if split_level is None else float(split_level)
        if math.isnan(level):
            splitter = None
        elif self.config.split_on == 'motion':
            splitter = MotionSplitter(max_speed=level, min_part=min_run, settle=SPLIT_SETTLE)
        else:
            splitter = RunSplitter(self.neutral_.decision_function, level=level,
                                   min_part=min_run, settle=SPLIT_SETTLE)
            if self.config.split_on == 'both':
                splitter = EitherSplitter(splitter, MotionSplitter(
                    max_speed=float(self.config.split_speed), min_part=min_run,
                    settle=SPLIT_SETTLE))
        tracker = RunTracker(
            confirm_windows=int(confirm_windows or self.confirm_windows_),
            min_run_windows=min_run,
            max_run_windows=int(max_run_windows or self.config.max_run_windows),
            context=context, keep_frames=keep_frames, splitter=splitter)
        if min(tracker.confirm_windows, tracker.min_run_windows, tracker.max_run_windows) < 1:
            raise ConfigError('confirm_windows, min_run_windows and max_run_windows must be '
                              '>= 1')
        return tracker
