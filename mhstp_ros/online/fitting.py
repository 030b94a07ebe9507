"""Fitting the segmentation and classification stages on windowed training clips.

One pass fits the neutral SVM, stage 1, stage 2, novelty and routing of an
:class:`~mhstp_ros.online.recognizer.OnlineRecognizer` whose window stage is fitted and whose
run rules are set. The final model runs it once; the segmentation calibration runs it for
every candidate and fold on subsets of the same windows.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from mhstp_ros.errors import ConfigError
from mhstp_ros.learn.reduction import linear_map
from mhstp_ros.online.calibration import calibrate_routing
from mhstp_ros.online.confidence import calibrate_confidence, uncalibrated
from mhstp_ros.online.overlap import Pending
from mhstp_ros.online.progress import PhaseTimer
from mhstp_ros.online.training import (
    FINAL_NEUTRAL,
    TrainingClip,
    TrainingRuns,
    cached_vector,
    training_runs,
)

if TYPE_CHECKING:  # annotations only: the recognizer imports this module and passes itself
    from mhstp_ros.online.recognizer import OnlineRecognizer

__all__ = ['fit_stages']


def fit_stages(rec: OnlineRecognizer, clips: Sequence[TrainingClip], n_edge: int, cache: dict,
               *, final: bool = False, threads: bool = False,
               timer: PhaseTimer | None = None) -> dict:
    """Fit neutral SVM, stage 1, stage 2, novelty and routing of ``rec`` on ``clips``.

    ``n_edge``: edge windows of the automatic neutral labels. ``cache`` keeps window
    vectors and stage-2 rows between the calibrations' refits on the same windows.
    ``final``: the final model: the stage-2 PCA is refitted per subject fold for the
    novelty threshold (the inner models do not use novelty), and a neutral SVM the
    calibration fitted on these clips for this ``n_edge`` (``cache`` key
    :data:`~mhstp_ros.online.training.FINAL_NEUTRAL`) is taken as it is. ``threads``:
    stage 2 and novelty are fitted in a thread beside the action graph (:mod:`.overlap`;
    the same model). ``timer``: times the phases ``neutral SVM``,
    ``action graph``, ``stage 2`` and ``routing`` (:data:`mhstp_ros.online.progress.PHASES`;
    with ``threads`` a phase's time is how long the main thread spent in it); the inner
    refits pass none.

    Returns:
        Counts for the model's training report (windows, neutral windows, runs).
    """
    c = rec.config
    neutral = rec.segmenter_.training_labels(clips, n_edge)
    vecs = np.stack([cached_vector(rec.windows_, w, cache)
                     for clip in clips for w in clip.windows])
    runs = training_runs(clips, vecs, neutral, c.segmentation.neutral_classes)
    flat = runs.flat
    if flat.size < 2:
        # e.g. long time windows on short clips: the n_edge windows at each end cover
        # whole clips
        raise ConfigError(
            f'only {flat.size} of {len(neutral)} training windows are non-neutral '
            f'({len(runs.index)} of {len(clips)} samples have any) with labels '
            f'{c.segmentation.labels!r} and n_edge {n_edge}: nothing to learn the actions '
            'from; use shorter windows, a smaller n_edge, or labels motion / ground-truth')
    timer = timer if timer is not None else PhaseTimer()
    cl = rec.classifier_
    lengths = runs.lengths

    def stage2() -> tuple[Callable, Callable]:
        return _fit_stage2(rec, runs, clips, cache, final)

    with timer.phase('neutral SVM'):
        fitted = cache.pop((FINAL_NEUTRAL, n_edge), None) if final else None
        if fitted is not None:
            rec.segmenter_.neutral_ = fitted
        else:
            rec.segmenter_.fit_neutral(vecs, neutral)
    # stage 2 and novelty read neither the neutral SVM nor the graph; started after the
    # SVM, whose libsvm fit reseeds the random state stage 2's liblinear fits draw from
    pending = Pending(stage2, thread=True, name='mhstp-stage2') if threads else None
    try:
        with timer.phase('action graph'):
            cl.stage1.fit(vecs[flat], lengths, runs.labels,
                          novelty_quantile=c.novelty.quantile)
    except BaseException:
        if pending is not None:                    # no thread outlives a failed fit
            with contextlib.suppress(BaseException):
                pending.result()
        raise
    with timer.phase('stage 2'):
        fit2, predict2 = pending.result() if pending is not None else stage2()
    threshold, report, held = float(c.routing.relative_threshold), None, None
    if c.mode == '3b' and c.routing.method == 'calibrated':
        with timer.phase('routing', int(c.inner_folds)) as step:
            threshold, report, held = calibrate_routing(
                cl.stage1, cl.stage1.reduce(vecs[flat]), lengths, np.asarray(runs.labels),
                np.asarray(runs.subjects), fit2, predict2, n_folds=c.inner_folds,
                fallback=c.routing.relative_threshold, step=step)
    else:
        timer.skip('routing')
    cl.set_routing(threshold, report)
    # the routing's held-out runs calibrate the published confidences (no extra refit)
    t1, t2 = cl.stage1.temperature_, cl.stage2.temperature
    cl.set_confidence(
        calibrate_confidence(held, t1, t2) if held is not None else uncalibrated(
            t1, t2, 'no held-out runs (routing not calibrated on inner folds): the '
                    'training-fit temperatures are kept'))
    return {'n_windows': int(len(vecs)), 'n_neutral_windows': int(neutral.sum()),
            'n_runs': len(runs.index)}


def _fit_stage2(rec: OnlineRecognizer, runs: TrainingRuns, clips: Sequence[TrainingClip],
                cache: dict, cross_fit_novelty: bool) -> tuple[Callable, Callable]:
    """Fit stage 2 and novelty; returns the refit / predict pair routing calibrates with."""
    c = rec.config
    cl = rec.classifier_
    s2 = cl.stage2
    labels = np.asarray(runs.labels)
    if c.stage2.features == 'batch':
        # the offline recognizer on the whole training clips; the training runs' own
        # features (with context, within their clip) serve routing only
        grid, bones = rec.windows_.mhstp_config_, rec.windows_.bone_lengths_
        samples = [clips[k].sample for k in runs.clips]
        s2.fit(samples, cache, grid, bones)
        ref = s2.model_.mhstp_part(
            np.vstack([s2.clip_rows(s, cache, grid, bones)[:1] for s in samples]))
        cl.novelty.fit(linear_map(s2.model_.reducer_, ref), runs.subjects,
                       ref if cross_fit_novelty and c.stage2.reduction.method == 'pca' else None,
                       dim=c.stage2.reduction.n_components, n_folds=c.inner_folds)
        spans = [(ix[0], ix[-1], lo, hi) for ix, (lo, hi) in zip(runs.index, runs.spans,
                                                                strict=True)]

        def fit2(train):
            return s2.fit_clips([samples[i] for i in train], cache, grid, bones)

        def predict2(model, test):
            x = np.vstack([s2.run_rows(runs.windows, *spans[i], cache) for i in test])
            return model.scores_features(x), [str(k) for k in model.classes_]
    else:
        # the classifier on superposed training runs
        full = np.stack([s2.run_vector(runs.windows[ix[0]:ix[-1] + 1], cache)
                         for ix in runs.index])
        s2.fit(full, labels)
        cl.novelty.fit(linear_map(s2.reducer_, full), runs.subjects)

        def fit2(train):
            return s2.fit_models(full[train], labels[train])

        def predict2(model, test):
            clf = model[1]
            return (clf.class_scores(linear_map(model[0], full[test])),
                    [str(k) for k in clf.classes_])
    return fit2, predict2
