"""The inner folds of the segmentation calibration: held-out streams, refits and replays.

:func:`mhstp_ros.online.calibration.calibrate_segmentation` deals the training subjects
into folds; per fold, :class:`FoldCalibration` windows the held-out subjects' continuous
streams, refits the model without them for every ``n_edge`` candidate and counts the
detections of every run rule's replay. The folds are independent until their counts are
pooled, so they can run in their own processes
(:class:`~mhstp_ros.online.fold_pool.FoldPool`); what they read from the training set is
computed once before (:func:`prefill`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from mhstp_ros.errors import ConfigError
from mhstp_ros.learn.folds import distinct_subjects
from mhstp_ros.online.action_points import recording_key
from mhstp_ros.online.decision import Decision
from mhstp_ros.online.overlap import Pending
from mhstp_ros.online.streams import concatenate_samples, match_instances, recording_stream
from mhstp_ros.online.training import (
    FINAL_NEUTRAL,
    TrainingClip,
    cached_vector,
    share_frame_features,
    training_runs,
)
from mhstp_ros.online.windows import compact_window

if TYPE_CHECKING:  # annotations only: the recognizer imports this module and passes itself
    from mhstp_ros.online.recognizer import OnlineRecognizer
    from mhstp_ros.online.session import RecognitionSession

__all__ = ['CALIBRATION_POINT_WINDOW_S', 'INNER_NEUTRAL_SAMPLES', 'FoldCalibration',
           'counted', 'prefill', 'stream_plans']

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


def _replay(session: RecognitionSession, stream: tuple, scores: np.ndarray
            ) -> tuple[int, int, int]:
    """(true, false, missed) detections of ``session`` on a precomputed stream.

    ``stream`` is ``(truth, windows, window vectors, last time)``, ``scores`` the model's
    neutral score per window (> 0 neutral; also the run splitter's marks). Action points
    count a decision within :data:`CALIBRATION_POINT_WINDOW_S` of the point.
    """
    truth, wins, vecs, t_last = stream
    out: list[Decision] = []
    for w, v, s in zip(wins, vecs, scores, strict=True):
        out += session.push_window(0, w, v, score=s)
    out += session.flush(t_last)
    m, false_pos, missed = match_instances(out, truth, CALIBRATION_POINT_WINDOW_S)
    return len(m), len(false_pos), len(missed)


def stream_plans(rec: OnlineRecognizer, clips: Sequence[TrainingClip],
                  folds: list[np.ndarray], *, gap_s: float = 1.0) -> list[list]:
    """Per fold, the held-out subjects' continuous streams as frames (not yet windowed).

    Clips cut from a recording (stream samples) are replayed as the whole recording with its
    instances (:func:`~mhstp_ros.online.streams.recording_stream`); the other clips of a
    held-out subject are joined into one stream with ``gap_s`` of neutral hold between
    them, in the same clip order for every gap (one seeded generator draws the orders of
    every fold in turn, so they are drawn here, once, before the folds are worked on).
    """
    rng = np.random.default_rng(rec.config.random_state)
    plans = []
    for fold in folds:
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
            built.append(concatenate_samples([group[i] for i in order], gap_s=gap_s,
                                             fps=1.0 / max(dt, 1e-3)))
        plans.append(built)
    return plans


def window_streams(rec: OnlineRecognizer, built: Sequence) -> list[tuple]:
    """One fold's planned streams as replayable ``(truth, windows, vectors, last time)``."""
    neutral_classes = rec.config.segmentation.neutral_classes
    out = []
    for st in built:
        wins, _, _ = rec.windows_.sample_windows(st.sequence.times, st.sequence.positions)
        if not wins:
            continue
        # not through the training cache: it is keyed by window identity, and these windows
        # are replaced (their raw grids held as uint8, lossless, as a live run keeps them
        # until every candidate is replayed), so a freed one's id could be reused
        vecs = [rec.windows_.vector(w.raw) for w in wins]
        wins = [replace(w, raw=compact_window(w.raw)) for w in wins]
        truth = [t for t in st.truth if t[0] not in neutral_classes]
        out.append((truth, wins, vecs, float(st.sequence.times[-1])))
    return out


def prefill(rec: OnlineRecognizer, clips: Sequence[TrainingClip], edges: Sequence[int],
             cache: dict, *, background: bool = False) -> None:
    """Put what the inner refits and the final fit read into ``cache`` before the folds.

    The window vectors of every training window and, with the batch stage 2, the stage-2
    rows of every action clip and of its training run under each ``n_edge`` candidate
    (what the routing calibrations decide): each is needed by two of three folds' refits
    and by the final fit, so it is computed once, in the calling process, before fold
    workers fork.

    ``background``: meanwhile a thread (:class:`~mhstp_ros.online.overlap.Pending`) fits the
    final model's neutral SVM for the first ``n_edge`` candidate, the one ties go to, on
    every training clip (``cache`` key :data:`~mhstp_ros.online.training.FINAL_NEUTRAL`):
    it runs in libsvm beside the featurisation, and the final fit takes it when that
    candidate is chosen. It ends before this returns. A fit that fails is left to the
    final fit, which raises its error if that candidate is chosen.
    """
    vecs = np.stack([cached_vector(rec.windows_, w, cache) for clip in clips
                     for w in clip.windows])
    seg = rec.segmenter_
    early = None
    if background and edges:
        def neutral_svm():
            return seg.new_neutral(vecs, seg.training_labels(clips, edges[0]))

        early = Pending(neutral_svm, thread=True, name='mhstp-neutral')
    try:
        _stage2_rows(rec, clips, edges, cache, vecs)
    finally:
        if early is not None:
            try:
                cache[FINAL_NEUTRAL, edges[0]] = early.result()
            except Exception:                               # noqa: BLE001 - see docstring
                pass


def _stage2_rows(rec: OnlineRecognizer, clips: Sequence[TrainingClip], edges: Sequence[int],
                 cache: dict, vecs: np.ndarray) -> None:
    """The batch stage 2's clip rows and training-run rows of :func:`prefill`."""
    c = rec.config
    if c.stage2.features != 'batch':
        return
    s2 = rec.classifier_.stage2
    grid, bones = rec.windows_.mhstp_config_, rec.windows_.bone_lengths_
    for clip in clips:
        if clip.sample.label not in c.segmentation.neutral_classes:
            s2.clip_rows(clip.sample, cache, grid, bones)
    for edge in edges:
        neutral = rec.segmenter_.training_labels(clips, edge)
        runs = training_runs(clips, vecs, neutral, c.segmentation.neutral_classes)
        s2.fill_run_rows(runs.windows, [(ix[0], ix[-1], lo, hi) for ix, (lo, hi)
                                        in zip(runs.index, runs.spans, strict=True)],
                         cache, grid, bones)


class FoldCalibration:
    """One inner fold of :func:`~mhstp_ros.online.calibration.calibrate_segmentation`.

    A :class:`~mhstp_ros.online.fold_pool.FoldPool` task: :meth:`refit` for each ``n_edge``
    candidate (the refit and the replays under every run rule) first, then :meth:`split`
    for each split level, with the rules chosen on the pooled counts of every fold.
    """

    def __init__(self, rec: OnlineRecognizer, clips: Sequence[TrainingClip],
                 fold: np.ndarray, plan: list, no_rest_plan: list | None, cache: dict,
                 memoise: bool):
        self.rec, self.clips, self.fold = rec, clips, fold
        self.plan, self.no_rest_plan = plan, no_rest_plan
        self.cache, self.memoise = cache, memoise
        self.models: dict[int, OnlineRecognizer] = {}
        self.streams: list[tuple] | None = None
        self.split_streams: list[tuple] | None = None

    def refit(self, edge: int, confirms: Sequence[int], min_runs: Sequence[int], *,
              step: Callable[[], None] | None = None) -> dict:
        """``{(edge, confirm, min_run): (tp, fp, fn)}`` of the refit for ``edge``.

        The model without this fold, its neutral labels from ``edge`` edge windows, replayed
        on the fold's held-out streams (windowed on the first call) under every run rule;
        empty when the refit fails (e.g. every window of the fold labelled neutral).
        ``step``: after the streams are windowed and after the refit and its replays.
        """
        if self.streams is None:
            self.streams = window_streams(self.rec, self.plan)
            if step is not None:
                step()
        c = self.rec.config
        seg = c.segmentation
        held = set(self.fold.tolist())
        train = [clip for i, clip in enumerate(self.clips) if i not in held]
        counts: dict[tuple[int, int, int], np.ndarray] = {}
        inner_cfg = replace(c, segmentation=replace(
            seg, n_edge=edge, n_edge_candidates=(), confirm_candidates=(),
            min_run_candidates=(),
            neutral_max_samples=min(seg.neutral_max_samples, INNER_NEUTRAL_SAMPLES)))
        inner = self.rec.inner_model(inner_cfg)
        if self.memoise:
            inner.classifier_.memo = {}
            share_frame_features(inner.classifier_.stage2, self.cache)
        try:
            inner.fit_stages(train, edge, self.cache)
        except ConfigError:
            inner = None
        if inner is not None:
            if self.no_rest_plan is not None:
                self.models[edge] = inner
            # the neutral scores depend on the model only: once per stream, not per
            # session setting
            scores_of = [inner.neutral_scores(np.stack(vecs))
                         for _, _, vecs, _ in self.streams]
            for confirm in confirms:
                for min_run in min_runs:
                    acc = counts.setdefault((edge, confirm, min_run),
                                            np.zeros(3, dtype=np.int64))
                    for stream, scores in zip(self.streams, scores_of, strict=True):
                        session = inner.new_session(confirm_windows=confirm,
                                                    min_run_windows=min_run,
                                                    split_level=math.nan)
                        acc += _replay(session, stream, scores)
        if step is not None:
            step()
        return counts

    def split(self, rules: tuple[int, int, int], levels: Sequence[float],
              which: Sequence[int], *, step: Callable[[], None] | None = None) -> dict:
        """``{i: (tp, fp, fn)}`` for ``levels[i]``, ``i`` in ``which``, of this fold's model.

        The model is this fold's refit for ``rules``' ``n_edge``; keyed by index: ``nan``
        (no split) is not a key that survives a pipe. On the gap-1 s streams and the same
        clips joined without rest (windowed, and scored by the model, on the first call);
        empty when that model's refit failed. A call per level lets the levels of the folds
        be dealt over the workers. ``step``: after the streams without rest (first call) and
        after the replays.
        """
        _, confirm, min_run = rules
        inner = self.models.get(rules[0])
        if self.split_streams is None:
            self.models = {} if inner is None else {rules[0]: inner}   # drop the others
            streams = [] if inner is None else [
                *self.streams, *window_streams(self.rec, self.no_rest_plan)]
            self.split_streams = [(st, inner.neutral_scores(np.stack(st[2])))
                                  for st in streams]
            if step is not None:
                step()
        counts: dict[int, np.ndarray] = {}
        if inner is not None:
            for i in which:
                acc = counts.setdefault(int(i), np.zeros(3, dtype=np.int64))
                for stream, scores in self.split_streams:
                    session = inner.new_session(confirm_windows=confirm,
                                                min_run_windows=min_run,
                                                split_level=levels[int(i)])
                    acc += _replay(session, stream, scores)
        if step is not None:
            step()
        return counts
