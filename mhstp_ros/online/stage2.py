"""Stage 2 of a run's classification: one full MH-STP of the run and its classifier.

Two ways to build it (``Stage2Config.features``):

* :class:`BatchStage2` (default): the run's buffered frames, with context windows, go through
  the offline recogniser (:class:`~mhstp_ros.offline.recognizer.OfflineRecognizer`: body grid,
  arm and direction grids, trajectory and kinematics views) trained on the whole training
  clips;
* :class:`SuperposedStage2` (the thesis' way): the run's raw short MH-STPs superposed into one
  full MH-STP (thesis Figure 33, :func:`superposed_vector`), reduced and classified.

Both give, for one run, its reduced MH-STP row (what novelty compares), the class scores
and the class labels (:meth:`BatchStage2.run_scores`); ``softmax(scores / temperature)`` is
the classifier's own probability (``temperature`` fitted on its training scores), which
:mod:`mhstp_ros.online.confidence` recalibrates on held-out runs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.special import softmax

from mhstp_ros.core import mhstp
from mhstp_ros.core.skeleton import Sample
from mhstp_ros.core.streaming import ShortWindow, superpose_windows
from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.learn.classifiers import make_classifier, scores_unchecked
from mhstp_ros.learn.reduction import linear_map, make_reducer
from mhstp_ros.offline.config import recognizer_params
from mhstp_ros.offline.recognizer import OfflineRecognizer
from mhstp_ros.online.config import Stage2Config
from mhstp_ros.online.state import FittedState
from mhstp_ros.online.windows import pool_grid, window_frames, window_vector

__all__ = ['BatchStage2', 'SuperposedStage2', 'make_stage2', 'superposed_vector']


def superposed_vector(raws: Sequence[np.ndarray], n_frames: Sequence[int],
                      segments: int = 3, soft: float = 0.0, pool: int = 1) -> np.ndarray:
    """Stage-2 feature of a run: its windows superposed into a ``segments``-segment MH-STP.

    Segment ``s`` is the superposition (thesis Figure 33) of the windows up to the end of
    the ``s``-th of ``segments`` equal parts of the run, i.e. the continuous-history MH-STP
    state at that time, as :func:`mhstp_ros.core.mhstp.full_mhstp` computes it in batch;
    ``soft`` > 0 applies the offline vicinity update (:func:`mhstp_ros.core.mhstp.vicinity`)
    to it; values are scaled over all segments together. One segment is the thesis'
    10x10x10x1 stage 2. ``pool`` > 1 max-pools the superposed grid first (:func:`pool_grid`:
    exactly the MH-STP of a ``pool`` times coarser grid), e.g. 30^3 windows -> a 15^3 stage 2.
    """
    raws = np.stack(raws)
    n_frames = np.asarray(n_frames)
    w = len(raws)
    ends = np.maximum((np.arange(1, segments + 1) * w) // segments, 1)
    grid = np.stack([superpose_windows(raws[:e], n_frames[:e]) for e in ends])
    return window_vector(mhstp.vicinity(pool_grid(grid, pool), soft))


def _unit(x: np.ndarray) -> np.ndarray:
    return x / max(np.linalg.norm(x), 1e-12)


class BatchStage2(FittedState):
    """The offline recogniser on the run's frames (trained on whole training clips).

    Trained on the clips, not on the runs the neutral SVM cuts out of them, so it does not
    depend on the segmentation (one fit per training set, cached by the calibrations).

    Args:
        config: stage-2 settings.

    Fitted state: ``model_`` (an :class:`~mhstp_ros.offline.recognizer.OfflineRecognizer`
    whose featurizer carries the bone lengths of the window stage).
    """

    FITTED_ESTIMATORS = ('model_',)

    def __init__(self, config: Stage2Config | None = None):
        self.config = config or Stage2Config()

    def new_model(self, grid: mhstp.MHSTPConfig, bone_lengths: np.ndarray,
                  n_rows: int | None = None) -> OfflineRecognizer:
        """Unfitted offline recogniser of this stage, its featurizer ready.

        Built from :meth:`Stage2Config.offline_config
        <mhstp_ros.online.config.Stage2Config.offline_config>` of the short-window ``grid``
        as :meth:`OfflineRecognizer.from_config` builds an offline one, except that the
        bone lengths are not learned: they are the window stage's ``bone_lengths``.
        ``n_rows``: training rows it will be fitted on (the reduced dimension is at most
        ``n_rows - 1``).
        """
        params = recognizer_params(self.config.offline_config(grid))
        if n_rows is not None:
            params['n_components'] = max(1, min(int(params['n_components']), n_rows - 1))
        model = OfflineRecognizer(**params, learn_sizes=False)
        model.featurizer_ = model.make_featurizer()
        model.featurizer_.bone_lengths_ = np.asarray(bone_lengths, dtype=np.float64)
        model.featurizer_.fitted_ = True
        return model

    def clip_rows(self, sample: Sample, cache: dict, grid: mhstp.MHSTPConfig,
                  bone_lengths: np.ndarray) -> np.ndarray:
        """Training rows of one clip (its interval; augmented copies when enabled)."""
        key = ('s2clip', id(sample))
        if key not in cache:
            cache[key] = self._featurizer(cache, grid, bone_lengths).transform_train([sample])[0]
        return cache[key]

    def _featurizer(self, cache: dict, grid: mhstp.MHSTPConfig, bone_lengths: np.ndarray):
        """The (not learned) featurizer of this stage's models, one per ``cache``."""
        if 's2featurizer' not in cache:
            cache['s2featurizer'] = self.new_model(grid, bone_lengths).featurizer_
        return cache['s2featurizer']

    def fit_clips(self, samples: Sequence[Sample], cache: dict, grid: mhstp.MHSTPConfig,
                  bone_lengths: np.ndarray) -> OfflineRecognizer:
        """An offline recogniser fitted on the clips ``samples`` (cached per clip set)."""
        key = ('s2model', tuple(sorted(id(s) for s in samples)))
        if key not in cache:
            rows = [self.clip_rows(s, cache, grid, bone_lengths) for s in samples]
            x = np.vstack(rows)
            y = np.concatenate([[s.label] * len(r) for s, r in zip(samples, rows, strict=True)])
            cache[key] = self.new_model(grid, bone_lengths, len(x)).fit_features(x, y)
        return cache[key]

    def fit(self, samples: Sequence[Sample], cache: dict, grid: mhstp.MHSTPConfig,
            bone_lengths: np.ndarray) -> BatchStage2:
        """Fit on the training clips ``samples``."""
        self.model_ = self.fit_clips(samples, cache, grid, bone_lengths)
        return self

    @property
    def classes_(self) -> list[str]:
        """Class labels, sorted."""
        return [str(x) for x in self.model_.classes_]

    def vector(self, positions: np.ndarray) -> np.ndarray:
        """(1, D) features of a run's frames (F, 20, 3)."""
        return self.model_.featurizer_.transform_positions([positions])

    def run_rows(self, wins: Sequence[ShortWindow], first: int, last: int, lo: int, hi: int,
                 cache: dict) -> np.ndarray:
        """(1, D) features of the training run ``wins[first..last]`` of one clip.

        ``config.context`` windows each side are added, within the clip's windows
        ``lo..hi`` (cached by the windows' identity).
        """
        key, a, b = self._run_span(wins, first, last, lo, hi)
        if key not in cache:
            cache[key] = self.vector(window_frames(wins[a:b + 1]))
        return cache[key]

    def fill_run_rows(self, wins: Sequence[ShortWindow],
                      spans: Sequence[tuple[int, int, int, int]], cache: dict,
                      grid: mhstp.MHSTPConfig, bone_lengths: np.ndarray) -> None:
        """Put :meth:`run_rows` of every ``(first, last, lo, hi)`` of ``spans`` in ``cache``.

        Before any fit: the features are not learned, so the featurizer of
        :meth:`clip_rows` gives the rows a fitted model's :meth:`vector` gives.
        """
        for span in spans:
            key, a, b = self._run_span(wins, *span)
            if key not in cache:
                cache[key] = self._featurizer(cache, grid, bone_lengths).transform_positions(
                    [window_frames(wins[a:b + 1])])

    def _run_span(self, wins: Sequence[ShortWindow], first: int, last: int, lo: int, hi: int
                  ) -> tuple[tuple, int, int]:
        """Cache key and window range of a training run with its context."""
        ctx = int(self.config.context)
        a, b = max(first - ctx, lo), min(last + ctx, hi)
        return ('s2run', id(wins[a]), id(wins[b])), a, b

    @property
    def temperature(self) -> float:
        """Softmax temperature of the recogniser's scores, fitted on its training scores."""
        m = self.model_
        return float(m.fusion_temperature_ if m.uses_fusion else m.classifier_.temperature_)

    def run_scores(self, *, positions: np.ndarray | None = None, **_) -> tuple[
            np.ndarray, np.ndarray, list[str]]:
        """``(z, scores, classes)`` of one run from its frames with context ``positions``.

        ``z`` (1, dim) is the reduced MH-STP view, ``scores`` (n_classes,) every view's
        class scores summed.
        """
        if positions is None or len(positions) == 0:
            raise ConfigError('the batch stage 2 needs the frames of the run')
        m = self.model_
        z, *views = m.reduce_views(self.vector(positions))
        return z, m.scores_reduced(z, *views)[0], self.classes_

    def run_proba(self, **inputs) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """``(z, proba, classes)``: :meth:`run_scores` as the classifier's own softmax."""
        z, scores, classes = self.run_scores(**inputs)
        return z, softmax(scores / self.temperature), classes


class SuperposedStage2(FittedState):
    """Reducer + classifier on the run's superposed short MH-STPs (thesis 6.3.4).

    With ``arm_grid.enabled`` the arm grid's windows are superposed into
    ``arm_grid.segments`` segments and appended; each block is scaled to unit L2 norm, as
    the offline stacked features are.

    Fitted state: ``reducer_`` and ``classifier_``.
    """

    FITTED_ESTIMATORS = ('reducer_', 'classifier_')

    def __init__(self, config: Stage2Config | None = None):
        self.config = config or Stage2Config()

    def vector(self, raws: Sequence[np.ndarray], n_frames: Sequence[int],
               extras: Sequence[tuple] = ()) -> np.ndarray:
        """Stage-2 feature of a run from its windows' raw grids, frames and extra grids."""
        c = self.config
        main = superposed_vector(list(raws), list(n_frames), c.segments, c.soft, c.pool)
        if not c.arm_grid.enabled:
            return main
        if len(extras) != len(raws) or any(len(e) != 1 for e in extras):
            raise ConfigError('stage2.arm_grid needs the arm-grid window of every run window')
        arm = superposed_vector([e[0] for e in extras], list(n_frames), c.arm_grid.segments,
                                c.soft)
        return np.concatenate([_unit(main), _unit(arm)])

    def run_vector(self, wins: Sequence[ShortWindow], cache: dict) -> np.ndarray:
        """:meth:`vector` of consecutive windows ``wins`` (cached by the first and count)."""
        key = ('s2', id(wins[0]), len(wins))
        if key not in cache:
            cache[key] = self.vector([w.raw for w in wins], [w.n_frames for w in wins],
                                     [w.extra for w in wins])
        return cache[key]

    def fit_models(self, full: np.ndarray, labels: np.ndarray) -> tuple:
        """``(reducer, classifier)`` fitted on superposed runs ``full`` (n, D)."""
        c = self.config
        d = max(1, min(int(c.reduction.n_components), len(labels) - 1))
        reducer = make_reducer(c.reduction.method, d).fit(full, labels)
        clf = make_classifier(c.classifier.kind, **c.classifier.params()).fit(
            linear_map(reducer, full), labels)
        return reducer, clf

    def fit(self, full: np.ndarray, labels: np.ndarray) -> SuperposedStage2:
        """Fit on the superposed training runs ``full`` (n, D) with labels."""
        self.reducer_, self.classifier_ = self.fit_models(full, labels)
        return self

    @property
    def classes_(self) -> list[str]:
        """Class labels, sorted."""
        return [str(x) for x in self.classifier_.classes_]

    @property
    def temperature(self) -> float:
        """Softmax temperature of the classifier, fitted on its training scores."""
        return float(self.classifier_.temperature_)

    def run_scores(self, *, raws: Sequence[np.ndarray] = (), n_frames: Sequence[int] = (),
                   extras: Sequence[tuple] = (), **_) -> tuple[np.ndarray, np.ndarray,
                                                                list[str]]:
        """``(z, scores, classes)`` of one run from its windows (see :meth:`vector`)."""
        full = self.vector(raws, n_frames, extras)
        z = linear_map(self.reducer_, full[None])
        return z, scores_unchecked(self.classifier_, z)[0], self.classes_

    def run_proba(self, **inputs) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """``(z, proba, classes)``: :meth:`run_scores` as the classifier's own softmax."""
        z, scores, classes = self.run_scores(**inputs)
        return z, softmax(scores / self.temperature), classes


def make_stage2(config: Stage2Config) -> BatchStage2 | SuperposedStage2:
    """The stage 2 that ``config.features`` names."""
    if config.features == 'batch':
        return BatchStage2(config)
    if config.features == 'superposed':
        return SuperposedStage2(config)
    raise ModelError(f'unknown stage2.features {config.features!r}')
