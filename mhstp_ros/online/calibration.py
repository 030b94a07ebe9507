"""Nested-fold calibrations of the online model, on the training subjects only.

* :func:`calibrate_segmentation` chooses ``n_edge``, ``confirm_windows`` and
  ``min_run_windows`` by detection F1 on held-out subjects' continuous streams;
* :func:`calibrate_routing` chooses the 3b relative threshold by held-out accuracy of the
  two stages on the training runs.

The thesis fixed these values on its own data; how much rest a clip holds at its ends, how
long a neutral pose must last to end an action, and how far the action graph can be trusted
all depend on the dataset, the people and the sensor, so they are fitted here. Subjects are
dealt into folds by :func:`mhstp_ros.learn.folds.subject_folds`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from mhstp_ros.errors import ConfigError
from mhstp_ros.learn.folds import distinct_subjects, subject_folds
from mhstp_ros.online.action_points import recording_key
from mhstp_ros.online.config import ROUTING_CANDIDATES
from mhstp_ros.online.decision import UNKNOWN, Decision
from mhstp_ros.online.stage1 import Stage1
from mhstp_ros.online.streams import concatenate_samples, match_instances, recording_stream
from mhstp_ros.online.training import TrainingClip, share_frame_features
from mhstp_ros.online.windows import compact_window

if TYPE_CHECKING:  # annotations only: the recognizer imports this module and passes itself
    from mhstp_ros.online.recognizer import OnlineRecognizer
    from mhstp_ros.online.session import RecognitionSession

__all__ = ['CALIBRATION_POINT_WINDOW_S', 'INNER_NEUTRAL_SAMPLES', 'calibrate_routing',
           'calibrate_segmentation', 'counted', 'segmentation_folds', 'segmentation_steps']

#: Held-out action points are detected by a decision at most this far from them (s): the
#: 1 s tolerance at which point detection is judged.
CALIBRATION_POINT_WINDOW_S = 1.0
#: The inner refits' neutral SVM is fitted on at most this many windows (RBF fit ~ n^2).
INNER_NEUTRAL_SAMPLES = 1500


def counted(items: Iterable, step: Callable[[], None] | None) -> Iterator:
    """Yield ``items``, calling ``step`` after the loop body of each (progress display)."""
    for item in items:
        yield item
        if step is not None:
            step()


def _replay(session: RecognitionSession, stream: tuple, neutral: np.ndarray
            ) -> tuple[int, int, int]:
    """(true, false, missed) detections of ``session`` on a precomputed stream.

    ``stream`` is ``(truth, windows, window vectors, last time)``, ``neutral`` the model's
    decision per window. Action points count a decision within
    :data:`CALIBRATION_POINT_WINDOW_S` of the point.
    """
    truth, wins, vecs, t_last = stream
    out: list[Decision] = []
    for w, v, n in zip(wins, vecs, neutral, strict=True):
        out += session.push_window(0, w, v, neutral=bool(n))
    out += session.flush(t_last)
    m, false_pos, missed = match_instances(out, truth, CALIBRATION_POINT_WINDOW_S)
    return len(m), len(false_pos), len(missed)


def _held_out_streams(rec: OnlineRecognizer, clips: Sequence[TrainingClip],
                      folds: list[np.ndarray], cache: dict,
                      step: Callable[[], None] | None = None) -> list[list[tuple]]:
    """Per fold, the held-out subjects' continuous streams.

    Clips cut from a recording (stream samples) are replayed as the whole recording with its
    instances (:func:`~mhstp_ros.online.streams.recording_stream`); the other clips of a
    held-out subject are joined into one stream with 1 s neutral holds between them.
    """
    seg = rec.config.segmentation
    rng = np.random.default_rng(rec.config.random_state)
    streams = []
    for fold in counted(folds, step):
        by_subject: dict[str, list] = {}
        by_recording: dict[tuple[str, int], list] = {}
        for i in fold:
            s = clips[i].sample
            if s.start_s is not None or s.end_s is not None:
                by_recording.setdefault(recording_key(s), []).append(s)
            else:
                by_subject.setdefault(str(s.subject), []).append(s)
        built = [recording_stream(group) for _, group in sorted(by_recording.items())]
        for subj in distinct_subjects(by_subject):
            group = by_subject[subj]
            order = rng.permutation(len(group))
            times = group[0].segment().times
            dt = float(np.median(np.diff(times))) if len(times) > 1 else 1 / 30
            built.append(concatenate_samples([group[i] for i in order], gap_s=1.0,
                                             fps=1.0 / max(dt, 1e-3)))
        out = []
        for st in built:
            wins, _, _ = rec.windows_.sample_windows(st.sequence.times, st.sequence.positions)
            if not wins:
                continue
            # not through ``cache``: it is keyed by window identity, and these windows are
            # replaced (their raw grids held as uint8, lossless, as a live run keeps them
            # until every candidate is replayed), so a freed one's id could be reused
            vecs = [rec.windows_.vector(w.raw) for w in wins]
            wins = [replace(w, raw=compact_window(w.raw)) for w in wins]
            truth = [t for t in st.truth if t[0] not in seg.neutral_classes]
            out.append((truth, wins, vecs, float(st.sequence.times[-1])))
        streams.append(out)
    return streams


def segmentation_folds(rec: OnlineRecognizer, clips: Sequence[TrainingClip]) -> int:
    """Inner folds :func:`calibrate_segmentation` deals the clips into (0: one subject)."""
    n = len(distinct_subjects(str(clip.sample.subject) for clip in clips))
    return 0 if n < 2 else min(int(rec.config.inner_folds), n)


def segmentation_steps(rec: OnlineRecognizer, clips: Sequence[TrainingClip]) -> int:
    """Steps :func:`calibrate_segmentation` reports (per fold: its streams, each refit)."""
    return segmentation_folds(rec, clips) * (1 + len(rec.segmenter_.candidates()[0]))


def calibrate_segmentation(rec: OnlineRecognizer, clips: Sequence[TrainingClip],
                           cache: dict | None = None, *, step: Callable[[], None] | None = None,
                           memoise: bool = True) -> tuple[tuple[int, int, int], dict]:
    """Choose ``n_edge``, ``confirm_windows`` and ``min_run_windows`` on inner folds.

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

    Every refit reads window vectors and stage-2 rows from ``cache`` (the final fit can
    pass the same dict on); every run an inner model decides is memoised
    (:attr:`RunClassifier.memo <mhstp_ros.online.classification.RunClassifier.memo>`),
    and the batch stage 2's run features are shared by all inner models
    (:func:`mhstp_ros.online.training.share_frame_features`): the same streams are
    replayed under every ``confirm_windows`` x ``min_run_windows`` candidate
    (``memoise=False`` computes every decision afresh: the same result, slower). ``step`` is
    called after each of :func:`segmentation_steps` steps (progress display).

    Returns:
        ``((n_edge, confirm_windows, min_run_windows), report)``.
    """
    c = rec.config
    seg = c.segmentation
    edges, confirms, min_runs = rec.segmenter_.candidates()
    default = rec.segmenter_.configured_rules()
    groups = [str(clip.sample.subject) for clip in clips]
    # one fold per subject when there are fewer than inner_folds: two training people
    # still say how much rest a clip has at its ends on this sensor
    k = segmentation_folds(rec, clips)
    if k == 0:
        return default, {'by': 'none', 'note': 'one training subject: no held-out '
                                               'person to fit the segmentation on'}
    folds = subject_folds(groups, k)
    cache = {} if cache is None else cache
    streams = _held_out_streams(rec, clips, folds, cache, step)
    counts: dict[tuple[int, int, int], np.ndarray] = {}     # (tp, fp, fn)
    for edge in edges:
        inner_cfg = replace(c, segmentation=replace(
            seg, n_edge=edge, n_edge_candidates=(), confirm_candidates=(),
            min_run_candidates=(),
            neutral_max_samples=min(seg.neutral_max_samples, INNER_NEUTRAL_SAMPLES)))
        for fold, fold_streams in counted(zip(folds, streams, strict=True), step):
            held = set(fold.tolist())
            train = [clip for i, clip in enumerate(clips) if i not in held]
            inner = rec.inner_model(inner_cfg)
            if memoise:
                inner.classifier_.memo = {}
                share_frame_features(inner.classifier_.stage2, cache)
            try:
                inner.fit_stages(train, edge, cache)
            except ConfigError:          # e.g. every window of a fold labelled neutral
                continue
            # the neutral decisions depend on the model only: once per stream, not per
            # session setting
            flags = [inner.neutral_windows(np.stack(vecs)) for _, _, vecs, _ in fold_streams]
            for confirm in confirms:
                for min_run in min_runs:
                    acc = counts.setdefault((edge, confirm, min_run),
                                            np.zeros(3, dtype=np.int64))
                    for stream, neutral in zip(fold_streams, flags, strict=True):
                        session = inner.new_session(confirm_windows=confirm,
                                                    min_run_windows=min_run)
                        acc += _replay(session, stream, neutral)
    f1 = {key: 2 * tp / (2 * tp + fp + fn) for key, (tp, fp, fn) in counts.items()
          if tp + fp + fn}
    if not f1:
        return default, {'by': 'subject', 'note': 'no candidate could be evaluated'}
    best = max(f1.values())
    chosen = next(key for key in f1 if f1[key] >= best - 1e-12)   # insertion order
    return chosen, {
        'by': 'subject', 'folds': k, 'objective': 'stream_f1',
        'stream_f1': {'/'.join(map(str, key)): round(v, 4) for key, v in f1.items()},
        'key': 'n_edge/confirm_windows/min_run_windows',
        'chosen': {'n_edge': chosen[0], 'confirm_windows': chosen[1],
                   'min_run_windows': chosen[2]}}


def calibrate_routing(stage1: Stage1, z: np.ndarray, lengths: np.ndarray, labels: np.ndarray,
                      groups: np.ndarray, fit2: Callable, predict2: Callable, *,
                      n_folds: int, fallback: float,
                      step: Callable[[], None] | None = None) -> tuple[float, dict]:
    """Choose the 3b relative threshold on inner folds of the training runs.

    The training runs ``z`` (graph features, runs concatenated, ``lengths`` windows each)
    are dealt into ``n_folds`` folds by subject ``groups`` (by run order when there are
    fewer subjects than folds); for each fold a graph (``stage1``'s settings, transitions as
    counted) and a stage 2 (``fit2(train run indices)``; ``predict2(model, test run
    indices)`` returns its labels) are refitted on the other folds, the held-out runs are
    decided by both stages, and the candidate of :data:`ROUTING_CANDIDATES` with the highest
    held-out accuracy wins (ties: the smallest, i.e. the most stage-1 decisions). The
    neutral segmentation and the graph's PCA are kept. ``fallback`` is used when no fold
    can be evaluated. ``step``: called after each fold (progress display).

    Returns:
        ``(threshold, report)``; ``threshold = inf`` sends every run to stage 2.
    """
    n_runs = len(labels)
    k = int(n_folds)
    if len(distinct_subjects(groups)) >= k:
        folds, by = subject_folds(groups, k), 'subject'
    else:
        folds, by = subject_folds(range(n_runs), k), 'run'   # each run its own group
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    s1_label = np.full(n_runs, UNKNOWN, dtype=object)
    margin = np.full(n_runs, np.nan)
    s2_label = np.full(n_runs, UNKNOWN, dtype=object)
    used = np.zeros(n_runs, dtype=bool)
    for test in counted(folds, step):
        train = np.setdiff1d(np.arange(n_runs), test)
        if test.size == 0 or len(set(labels[train])) < 2:
            continue
        win = np.concatenate([np.arange(starts[i], starts[i] + lengths[i]) for i in train])
        graph = stage1.new_graph(len(win), transitions='counts').fit(
            z[win], lengths[train], labels[train])
        pred2 = predict2(fit2(train), test)
        for i, p2 in zip(test, pred2, strict=True):
            res = graph.classify_run(z[starts[i]:starts[i] + lengths[i]])
            s1_label[i] = UNKNOWN if res.label is None else res.label
            margin[i] = res.margin
            s2_label[i] = p2
            used[i] = True
    if not used.any():
        return float(fallback), {'by': by, 'runs': 0,
                                 'chosen': 'inf' if math.isinf(fallback) else fallback}
    y = labels[used]
    s1, m, s2 = s1_label[used], margin[used], s2_label[used]
    accuracy = {}
    for thr in ROUTING_CANDIDATES:
        to2 = (s1 == UNKNOWN) | ~(m >= math.log(thr)) if math.isfinite(thr) \
            else np.ones(len(y), dtype=bool)
        accuracy[thr] = float(np.mean(np.where(to2, s2 == y, s1 == y)))
    best = max(accuracy.values())
    chosen = min(t for t, a in accuracy.items() if a >= best - 1e-12)
    report = {'by': by, 'folds': k, 'runs': int(used.sum()),
              'accuracy': {('inf' if math.isinf(t) else f'{t:g}'): round(a, 4)
                           for t, a in accuracy.items()},
              'chosen': 'inf' if math.isinf(chosen) else chosen}
    return float(chosen), report
