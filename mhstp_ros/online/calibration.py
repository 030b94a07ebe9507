"""Nested-fold calibrations of the online model, on the training subjects only.

* :func:`calibrate_segmentation` chooses ``n_edge``, ``confirm_windows`` and
  ``min_run_windows`` by detection F1 on held-out subjects' continuous streams, then the
  run split's ``split_level`` (or no split) on those streams and the same clips without
  rest between them;
* :func:`calibrate_routing` chooses the 3b relative threshold by held-out accuracy of the
  two stages on the training runs, and keeps both stages' held-out class scores
  (:class:`HeldOutRuns`) for the confidence calibration (:mod:`mhstp_ros.online.confidence`).

The thesis fixed these values on its own data; how much rest a clip holds at its ends, how
long a neutral pose must last to end an action, and how far the action graph can be trusted
all depend on the dataset, the people and the sensor, so they are fitted here. Subjects are
dealt into folds by :func:`mhstp_ros.learn.folds.subject_folds`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import product
from typing import TYPE_CHECKING

import numpy as np

from mhstp_ros.learn.folds import distinct_subjects, subject_folds
from mhstp_ros.online.config import ROUTING_CANDIDATES
from mhstp_ros.online.decision import UNKNOWN
from mhstp_ros.online.fold_pool import FoldPool
from mhstp_ros.online.segmentation_folds import (
    CALIBRATION_POINT_WINDOW_S,
    INNER_NEUTRAL_SAMPLES,
    FoldCalibration,
    counted,
    prefill,
    stream_plans,
)
from mhstp_ros.online.stage1 import Stage1

if TYPE_CHECKING:  # annotations only: the recognizer imports this module and passes itself
    from mhstp_ros.online.recognizer import OnlineRecognizer
    from mhstp_ros.online.training import TrainingClip

__all__ = ['CALIBRATION_POINT_WINDOW_S', 'INNER_NEUTRAL_SAMPLES', 'HeldOutRuns',
           'calibrate_routing',
           'calibrate_segmentation', 'counted', 'segmentation_folds', 'segmentation_steps']


def segmentation_folds(rec: OnlineRecognizer, clips: Sequence[TrainingClip]) -> int:
    """Inner folds :func:`calibrate_segmentation` deals the clips into (0: one subject)."""
    n = len(distinct_subjects(str(clip.sample.subject) for clip in clips))
    return 0 if n < 2 else min(int(rec.config.inner_folds), n)


def segmentation_steps(rec: OnlineRecognizer, clips: Sequence[TrainingClip]) -> int:
    """Steps :func:`calibrate_segmentation` reports.

    Per fold: its streams and each refit; with split candidates also its streams without
    rest and the replays of each level.
    """
    levels = len(rec.segmenter_.split_candidates())
    split = 1 + levels if levels > 1 else 0
    return segmentation_folds(rec, clips) * (1 + len(rec.segmenter_.candidates()[0]) + split)


def calibrate_segmentation(rec: OnlineRecognizer, clips: Sequence[TrainingClip],
                           cache: dict | None = None, *, step: Callable[[], None] | None = None,
                           memoise: bool = True, jobs: int = 1
                           ) -> tuple[tuple[int, int, int, float], dict]:
    """Choose ``n_edge``, ``confirm_windows``, ``min_run_windows`` and the split on inner folds.

    The training subjects are dealt into ``inner_folds`` folds (one per subject when there
    are fewer; with a single subject the configured values are kept and the report says
    why). For each ``n_edge`` candidate the whole model (neutral SVM, graph, stage 2,
    routing) is refitted on the other folds; the held-out subjects' clips are joined into
    one continuous stream per subject (:func:`mhstp_ros.online.streams.concatenate_samples`;
    samples cut from a recording: that whole recording) and replayed through a live session
    for every ``confirm_windows`` x ``min_run_windows`` candidate. The objective is the
    pooled detection F1 on those streams (a detection counts when its label is right and its
    span overlaps the clip, or it is decided within :data:`CALIBRATION_POINT_WINDOW_S` of an
    action point): what a robot lives on.
    Accuracy on the pre-cut clips alone would prefer the narrowest edge, which leaves the
    neutral SVM blind to the rest between actions. Ties go to the earlier candidates.
    ``rec`` has its window stage fitted on the whole training set.

    Every refit reads window vectors and stage-2 rows from ``cache``, filled for every
    training clip first (the final fit can pass the same dict on); every run an inner
    model decides is memoised
    (:attr:`RunClassifier.memo <mhstp_ros.online.classification.RunClassifier.memo>`),
    and the batch stage 2's run features are shared by all inner models of a fold
    (:func:`mhstp_ros.online.training.share_frame_features`): the same streams are
    replayed under every ``confirm_windows`` x ``min_run_windows`` candidate
    (``memoise=False`` computes every decision afresh: the same result, slower). ``step`` is
    called after each of :func:`segmentation_steps` steps (progress display).
    ``jobs`` > 1: the folds are worked on in that many forked processes at once
    (:class:`~mhstp_ros.online.fold_pool.FoldPool`; the same counts, so the same result),
    and the final model's neutral SVM for the first ``n_edge`` candidate is fitted into
    ``cache`` beside the prefill (:func:`~mhstp_ros.online.segmentation_folds.prefill`).

    With several split candidates (:meth:`Segmenter.split_candidates
    <mhstp_ros.online.segmentation.Segmenter.split_candidates>`: the levels and no split),
    the split is chosen last, for the chosen rules and their inner models: by the pooled
    F1 on the same streams and on the held-out clips joined without any gap (the next clip
    starts one frame after the last one), so a split that cuts actions apart where there
    is rest costs as much as one that finds the boundaries where there is none.

    Returns:
        ``((n_edge, confirm_windows, min_run_windows, split_level), report)``
        (``split_level`` ``nan``: no split).
    """
    edges, confirms, min_runs = rec.segmenter_.candidates()
    levels = rec.segmenter_.split_candidates()
    default = (*rec.segmenter_.configured_rules(), levels[0])
    groups = [str(clip.sample.subject) for clip in clips]
    # one fold per subject when there are fewer than inner_folds: two training people
    # still say how much rest a clip has at its ends on this sensor
    k = segmentation_folds(rec, clips)
    if k == 0:
        return default, {'by': 'none', 'note': 'one training subject: no held-out '
                                               'person to fit the segmentation on'}
    folds = subject_folds(groups, k)
    cache = {} if cache is None else cache
    plans = stream_plans(rec, clips, folds)
    no_rest = stream_plans(rec, clips, folds, gap_s=0.0) if len(levels) > 1 else [None] * k
    prefill(rec, clips, edges, cache, background=jobs > 1)

    def make(f: int) -> FoldCalibration:
        return FoldCalibration(rec, clips, folds[f], plans[f], no_rest[f], cache, memoise)

    with FoldPool(make, k, jobs) as pool:
        keys = list(product(edges, confirms, min_runs))
        # one unit per fold and n_edge, dealt round-robin over the folds
        units = [(f, (edge, confirms, min_runs)) for edge in edges for f in range(k)]
        counts = _pooled(pool.map('refit', units, step=step), keys)
        f1 = _f1(counts)
        if not f1:
            return default, {'by': 'subject', 'note': 'no candidate could be evaluated'}
        best = max(f1.values())
        chosen = next(key for key in f1 if f1[key] >= best - 1e-12)   # candidate order
        report = {
            'by': 'subject', 'folds': k, 'objective': 'stream_f1',
            'stream_f1': {'/'.join(map(str, key)): round(v, 4) for key, v in f1.items()},
            'key': 'n_edge/confirm_windows/min_run_windows',
            'chosen': {'n_edge': chosen[0], 'confirm_windows': chosen[1],
                       'min_run_windows': chosen[2]}}
        level = levels[0]
        if len(levels) > 1:
            units = [(f, (chosen, levels, (i,))) for i in range(len(levels))
                     for f in range(k)]
            level, report['split'] = _choose_split(
                _pooled(pool.map('split', units, step=step), range(len(levels))), levels)
    report['chosen']['split_level'] = None if math.isnan(level) else level
    return (*chosen, level), report


def _pooled(per_fold: Sequence[dict], keys: Sequence) -> dict:
    """The folds' ``{key: (tp, fp, fn)}`` summed, in the order of ``keys`` (the candidates).

    Keys no fold evaluated are left out; the order does not depend on which fold's refit
    failed, so ties go to the same candidate however the folds ran.
    """
    out = {}
    for key in keys:
        have = [res[key] for res in per_fold if key in res]
        if have:
            out[key] = np.sum(have, axis=0)
    return out


def _f1(counts: dict) -> dict:
    """Pooled F1 of ``{key: (tp, fp, fn)}`` (keys without any instance left out)."""
    return {key: 2 * tp / (2 * tp + fp + fn) for key, (tp, fp, fn) in counts.items()
            if tp + fp + fn}


def _choose_split(counts: dict, levels: Sequence[float]) -> tuple[float, dict]:
    """The split level (``nan``: none) with the best pooled F1 on gap-1 s and gap-0 streams.

    ``counts``: ``{index into levels: (tp, fp, fn)}``. Ties go to the earlier candidate
    (:meth:`Segmenter.split_candidates` order).
    """
    f1 = {levels[i]: v for i, v in _f1(counts).items()}
    name = {lv: 'none' if math.isnan(lv) else f'{lv:g}' for lv in levels}
    if not f1:
        return levels[0], {'note': 'no candidate could be evaluated'}
    best = max(f1.values())
    level = next(lv for lv in f1 if f1[lv] >= best - 1e-12)
    return level, {'objective': 'stream_f1 (gap 1 s and 0 s)',
                   'stream_f1': {name[lv]: round(v, 4) for lv, v in f1.items()},
                   'chosen': name[level]}


@dataclass
class HeldOutRuns:
    """What the routing calibration's inner models said about the runs they did not see.

    Attributes:
        labels: (n,) true label of each held-out run.
        folds: (n,) its inner fold.
        stage1_scores: (n, K) per-window action log scores of the inner action graph,
            columns the final model's classes (``-inf``: impossible or unknown to it).
        stage1_decided: (n,) whether stage 1 would publish its label for the run (decided
            and, in ``3b``, margin at least the chosen relative threshold).
        stage2_scores: (n, K) class scores of the inner stage 2 (``-inf``: a class it was
            not trained on).
        classes: the K class labels, sorted.
    """

    labels: np.ndarray
    folds: np.ndarray
    stage1_scores: np.ndarray
    stage1_decided: np.ndarray
    stage2_scores: np.ndarray
    classes: list[str]


def _columns(scores: np.ndarray, have: Sequence[str], classes: Sequence[str]) -> np.ndarray:
    """Score rows over ``have`` as columns of ``classes`` (``-inf`` where missing)."""
    scores = np.atleast_2d(np.asarray(scores, dtype=np.float64))
    out = np.full((len(scores), len(classes)), -np.inf)
    col = {c: i for i, c in enumerate(classes)}
    for j, c in enumerate(have):
        out[:, col[str(c)]] = scores[:, j]
    return out


def calibrate_routing(stage1: Stage1, z: np.ndarray, lengths: np.ndarray, labels: np.ndarray,
                      groups: np.ndarray, fit2: Callable, predict2: Callable, *,
                      n_folds: int, fallback: float,
                      step: Callable[[], None] | None = None
                      ) -> tuple[float, dict, HeldOutRuns | None]:
    """Choose the 3b relative threshold on inner folds of the training runs.

    The training runs ``z`` (graph features, runs concatenated, ``lengths`` windows each)
    are dealt into ``n_folds`` folds by subject ``groups`` (by run order when there are
    fewer subjects than folds); for each fold a graph (``stage1``'s settings, transitions as
    counted) and a stage 2 (``fit2(train run indices)``; ``predict2(model, test run
    indices)`` returns ``(scores, classes)``: its class scores of those runs, (n, K_fold),
    and the K_fold classes it was trained on) are refitted on the other folds, the held-out
    runs are decided by both stages, and the candidate of :data:`ROUTING_CANDIDATES` with
    the highest held-out accuracy wins (ties: the smallest, i.e. the most stage-1
    decisions). The neutral segmentation and the graph's PCA are kept. ``fallback`` is used
    when no fold can be evaluated. ``step``: called after each fold (progress display).

    Returns:
        ``(threshold, report, held_out)``; ``threshold = inf`` sends every run to stage 2;
        ``held_out`` (:class:`HeldOutRuns`, ``None`` when no fold could be evaluated) keeps
        both stages' held-out scores for the confidence calibration
        (:func:`mhstp_ros.online.confidence.calibrate_confidence`).
    """
    n_runs = len(labels)
    k = int(n_folds)
    if len(distinct_subjects(groups)) >= k:
        folds, by = subject_folds(groups, k), 'subject'
    else:
        folds, by = subject_folds(range(n_runs), k), 'run'   # each run its own group
    classes = stage1.classes_
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    s1_label = np.full(n_runs, UNKNOWN, dtype=object)
    margin = np.full(n_runs, np.nan)
    s2_label = np.full(n_runs, UNKNOWN, dtype=object)
    s1_scores = np.full((n_runs, len(classes)), -np.inf)
    s2_scores = np.full((n_runs, len(classes)), -np.inf)
    fold_of = np.full(n_runs, -1)
    used = np.zeros(n_runs, dtype=bool)
    for f, test in enumerate(counted(folds, step)):
        train = np.setdiff1d(np.arange(n_runs), test)
        if test.size == 0 or len(set(labels[train])) < 2:
            continue
        win = np.concatenate([np.arange(starts[i], starts[i] + lengths[i]) for i in train])
        graph = stage1.new_graph(len(win), transitions='counts').fit(
            z[win], lengths[train], labels[train])
        scores2, have2 = predict2(fit2(train), test)
        s2_scores[test] = _columns(scores2, have2, classes)
        have2 = np.asarray(have2)
        for i, row in zip(test, np.atleast_2d(scores2), strict=True):
            res = graph.classify_run(z[starts[i]:starts[i] + lengths[i]])
            s1_label[i] = UNKNOWN if res.label is None else res.label
            margin[i] = res.margin
            s1_scores[i] = _columns(res.scores[None] / lengths[i], graph.classes_, classes)[0]
            s2_label[i] = str(have2[int(np.argmax(row))])
            fold_of[i] = f
            used[i] = True
    if not used.any():
        return float(fallback), {'by': by, 'runs': 0,
                                 'chosen': 'inf' if math.isinf(fallback) else fallback}, None
    y = labels[used]
    s1, m, s2 = s1_label[used], margin[used], s2_label[used]
    accuracy = {}
    for thr in ROUTING_CANDIDATES:
        accuracy[thr] = float(np.mean(np.where(_to_stage2(s1, m, thr), s2 == y, s1 == y)))
    best = max(accuracy.values())
    chosen = min(t for t, a in accuracy.items() if a >= best - 1e-12)
    report = {'by': by, 'folds': k, 'runs': int(used.sum()),
              'accuracy': {('inf' if math.isinf(t) else f'{t:g}'): round(a, 4)
                           for t, a in accuracy.items()},
              'chosen': 'inf' if math.isinf(chosen) else chosen}
    held = HeldOutRuns(labels=np.asarray(y).astype(str), folds=fold_of[used],
                       stage1_scores=s1_scores[used],
                       stage1_decided=~_to_stage2(s1, m, chosen),
                       stage2_scores=s2_scores[used], classes=list(classes))
    return float(chosen), report, held


def _to_stage2(s1_label: np.ndarray, margin: np.ndarray, threshold: float) -> np.ndarray:
    """Which runs the relative ``threshold`` sends to stage 2 (3b routing)."""
    if not math.isfinite(threshold):
        return np.ones(len(s1_label), dtype=bool)
    with np.errstate(invalid='ignore'):
        return (s1_label == UNKNOWN) | ~(margin >= math.log(threshold))
