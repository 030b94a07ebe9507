"""Timed hot paths of the offline and online recognisers, for ``mhstp bench``.

Each function takes a :class:`mhstp_ros.cli.bench.BenchContext`-like object (sequences,
samples, bone lengths, repeat count, seeded RNG) and returns timing samples; the CLI owns the
registry and the targets, so the recognisers never import it.

Two yardsticks are measured in the same run on the same data, so a figure can be read as a
ratio that holds on a faster or slower machine: :func:`reference_frame` (a naive per-frame
MH-STP in plain numpy, the interpreter-bound kind of work of the streaming paths) and
:func:`reference_dense` (a Gram-matrix PCA of the thesis MH-STPs, the BLAS-bound kind of
work of the fits). Their code is deliberately simple and fixed: it must not get faster when the
pipeline does.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from mhstp_ros.core.normalization import learn_bone_lengths
from mhstp_ros.core.skeleton import natural_key
from mhstp_ros.errors import ConfigError
from mhstp_ros.features.featurizer import MHSTPFeaturizer
from mhstp_ros.features.frame_matching import STEPS, FrameNBNNClassifier, frame_features
from mhstp_ros.learn.classifiers import MeanCosineClassifier
from mhstp_ros.learn.reduction import OrthogonalClassLearning
from mhstp_ros.online.config import OnlineConfig
from mhstp_ros.online.early_warning import EarlySettings
from mhstp_ros.online.recognizer import OnlineRecognizer

__all__ = ['reference_frame', 'reference_dense', 'bench_offline_fit', 'bench_offline_classify',
           'bench_frames_classify', 'bench_push', 'bench_stage2_decision', 'bench_core_bodies',
           'REFERENCE_CELLS', 'REFERENCE_SEGMENTS', 'REFERENCE_DELAY', 'BODIES', 'STREAM_HZ']

#: Grid of the naive per-frame reference (the thesis' 10x10x10x3, delay 100 frames).
REFERENCE_CELLS, REFERENCE_SEGMENTS, REFERENCE_DELAY = 10, 3, 100
#: Simultaneous bodies and stream rate of :func:`bench_core_bodies`.
BODIES, STREAM_HZ = 16, 30.0


def naive_mhstp_frames(positions: np.ndarray, cells: int = REFERENCE_CELLS,
                       segments: int = REFERENCE_SEGMENTS,
                       delay: int = REFERENCE_DELAY) -> np.ndarray:
    """(segments, cells**3) MH-STP of one (F, 20, 3) sequence, updated frame by frame.

    The thesis 4.1.1 rule as the property tests state it (``M = delay`` where a joint
    touches a cell, else ``max(M - 1, 0)``), in a cube spanning the sequence's own joints
    (no normalisation, no bone points): the yardstick of :func:`reference_frame`.
    """
    pos = np.asarray(positions, dtype=np.float64)
    ok = np.isfinite(pos).all(axis=2)
    pts = pos[ok]
    lo = pts.min(axis=0) if len(pts) else np.zeros(3)
    span = np.maximum((pts.max(axis=0) if len(pts) else np.ones(3)) - lo, 1e-9)
    m = np.zeros(cells ** 3)
    out = np.zeros((segments, cells ** 3))
    bounds = np.linspace(0, len(pos), segments + 1).astype(int)
    for s in range(segments):
        for f in range(bounds[s], bounds[s + 1]):
            ijk = np.clip(((pos[f][ok[f]] - lo) / span * cells).astype(int), 0, cells - 1)
            touched = np.zeros(cells ** 3, dtype=bool)
            touched[(ijk[:, 0] * cells + ijk[:, 1]) * cells + ijk[:, 2]] = True
            m = np.where(touched, float(delay), np.maximum(m - 1.0, 0.0))
        out[s] = m
    return out


def reference_frame(ctx) -> list[float]:
    """Milliseconds per frame of :func:`naive_mhstp_frames`, one sample per sequence."""
    out = []
    for pos in ctx.sequences():
        times = []
        for _ in range(ctx.repeats):
            t0 = time.perf_counter()
            naive_mhstp_frames(pos)
            times.append(time.perf_counter() - t0)
        out.append(float(np.median(times)) * 1e3 / len(pos))
    return out


def reference_dense(ctx) -> list[float]:
    """Milliseconds of a plain PCA by the Gram matrix of the centred thesis MH-STPs.

    The same (n_samples, 3000) float64 matrix as ``offline.ocl_fit.full`` (every sample
    of the dataset): ``x @ x.T`` and its ``eigh``, the BLAS and LAPACK work a reducer fit
    is made of. At least 9 repeats (the median of a short LAPACK call is noisy).
    """
    x, _ = _bench_features(ctx)
    x = np.asarray(x, dtype=np.float64)
    x = x - x.mean(axis=0)
    out = []
    for _ in range(max(ctx.repeats, 9)):
        t0 = time.perf_counter()
        np.linalg.eigh(x @ x.T)
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def _bench_features(ctx) -> tuple[np.ndarray, np.ndarray]:
    """MH-STPs (10x10x10x3) and labels of ALL samples of the bench dataset, cached in ctx."""
    if 'offline_xy' not in ctx._cache:
        ds = ctx.dataset()
        if ds is None:
            raise ConfigError('offline benchmarks need a real dataset (not synthetic)')
        feat = MHSTPFeaturizer().fit(ds.samples)
        ctx._cache['offline_xy'] = (feat.transform(ds.samples),
                                    np.array([s.label for s in ds.samples]))
    return ctx._cache['offline_xy']


def bench_offline_fit(ctx) -> list[float]:
    """Seconds to fit OCL 40 on the MH-STPs of every sample of the dataset."""
    x, y = _bench_features(ctx)
    out = []
    for _ in range(max(ctx.repeats, 3)):
        t0 = time.perf_counter()
        OrthogonalClassLearning(n_components=40).fit(x, y)
        out.append(time.perf_counter() - t0)
    return out


def bench_offline_classify(ctx) -> list[float]:
    """Milliseconds to reduce (OCL 40) and mean-cosine classify one precomputed MH-STP."""
    x, y = _bench_features(ctx)
    red = OrthogonalClassLearning(n_components=40).fit(x, y)
    clf = MeanCosineClassifier().fit(red.transform(x), y)
    out = []
    for i in range(min(len(x), 200)):
        one = x[i:i + 1]
        t0 = time.perf_counter()
        clf.predict(red.transform(one))
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def bench_frames_classify(ctx) -> list[float]:
    """Milliseconds to score one 48-instant frame-view row against every sample's instants."""
    ds = ctx.dataset()
    if ds is None:
        raise ConfigError('offline benchmarks need a real dataset (not synthetic)')
    positions = [s.segment().positions for s in ds.samples]
    x = frame_features(positions, STEPS, bone_lengths=learn_bone_lengths(positions))
    clf = FrameNBNNClassifier(STEPS).fit(x, np.array([s.label for s in ds.samples]))
    out = []
    for i in range(min(len(x), 200)):
        one = x[i:i + 1]
        t0 = time.perf_counter()
        clf.class_scores(one)
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def _online_model(ctx) -> tuple:
    """``(recognizer, test samples)``: a default online model on the odd-numbered subjects.

    Trained once per run on the benchmark samples of the 1st, 3rd, ... subject (alternating
    split) and cached in ``ctx``; the other subjects' samples are the test sequences.
    """
    if 'online_model' not in ctx._cache:
        samples = ctx.samples()
        if not samples:
            raise ConfigError('the online benchmarks need a real dataset (not synthetic)')
        subjects = sorted({s.subject for s in samples}, key=natural_key)
        first = set(subjects[::2])
        train = [s for s in samples if s.subject in first]
        test = [s for s in samples if s.subject not in first] or samples[:10]
        rec = OnlineRecognizer(OnlineConfig(random_state=ctx.seed)).fit(train)
        ctx._cache['online_model'] = (rec, test)
    return ctx._cache['online_model']


def _replay(session, samples, body: int = 0, on_frame: Callable[[], None] | None = None
            ) -> list[tuple[float, int]]:
    """Push ``samples`` back to back (5 s apart) as one body; ``(ms, frames)`` per sample."""
    out = []
    t_next = 0.0
    for s in samples:
        seq = s.segment()
        t0 = time.perf_counter()
        n = 0
        for t, p in zip(seq.times, seq.positions, strict=True):
            try:
                session.push(body, t_next + float(t - seq.times[0]), p)
                n += 1
            except ValueError:
                pass
        session.flush(t_next + float(seq.times[-1] - seq.times[0]))
        out.append(((time.perf_counter() - t0) * 1e3, n))
        t_next += float(seq.times[-1] - seq.times[0]) + 5.0   # a gap: next body state
    return out


def bench_push(ctx) -> list[float]:
    """``mhstp bench`` entry: whole online core per frame (features + SVM + graph + stage 2).

    A mode-3b model (:func:`_online_model`); the test subjects' sequences are fed frame by
    frame through one session as one body. One timing sample per sequence: total
    ``session.push`` time (incl. every decision, stage 2 included) / frames, in ms.
    """
    rec, test = _online_model(ctx)
    return [ms / max(n, 1) for ms, n in _replay(rec.new_session(), test)]


def bench_push_early(ctx) -> list[float]:
    """:func:`bench_push` with the early warning on (default :class:`EarlySettings`).

    No class is watched, so no provisional decision ends a run's checks: every due check of
    every open run is scored, the upper bound of what the early warning adds per frame.
    """
    rec, test = _online_model(ctx)
    session = rec.new_session(early=EarlySettings(), early_labels=[])
    return [ms / max(n, 1) for ms, n in _replay(session, test)]


def bench_stage2_decision(ctx) -> list[float]:
    """Milliseconds of each session call that returned a stage-2 decision.

    The test sequences are replayed as in :func:`bench_push` (at most twice); every
    ``push`` or ``flush`` that returns a decision made by stage 2 (the full MH-STP of the
    run and the batch recogniser) is one sample: the cost of deciding a run by stage 2 on
    real runs, plus the one frame of window work that closed it. Only the session's public
    API is used, so the figure means the same whatever stage 2 does inside.
    """
    rec, test = _online_model(ctx)
    times: list[float] = []

    def timed(call, *args) -> None:
        t0 = time.perf_counter()
        decisions = call(*args)
        ms = (time.perf_counter() - t0) * 1e3
        if any(getattr(d, 'stage', None) == 2 for d in decisions or ()):
            times.append(ms)

    for _ in range(max(1, min(ctx.repeats, 2))):
        session = rec.new_session()
        t_next = 0.0
        for s in test:
            seq = s.segment()
            for t, p in zip(seq.times, seq.positions, strict=True):
                try:
                    timed(session.push, 0, t_next + float(t - seq.times[0]), p)
                except ValueError:
                    pass
            timed(session.flush, t_next + float(seq.times[-1] - seq.times[0]))
            t_next += float(seq.times[-1] - seq.times[0]) + 5.0
    return times


def bench_core_bodies(ctx, bodies: int = BODIES, hz: float = STREAM_HZ,
                      seconds: float = 10.0) -> list[float]:
    """CPU seconds per second of stream of the online core for ``bodies`` people at ``hz``.

    One session; body ``k`` replays the test sequences back to back from the ``k``-th on
    (:func:`_body_stream`), and the bodies are pushed in lockstep, frame by frame, until
    each has had ``seconds * hz`` frames (each frame counts as ``1 / hz`` of stream, whatever
    the dataset's rate). The process CPU time of all pushes (decisions included) divided
    by ``seconds`` is one sample; one sample per repeat (at most 3). Below 1.0 the whole
    core fits in one core.
    """
    rec, test = _online_model(ctx)
    frames = []
    for s in test:
        seq = s.segment()
        frames.append((np.asarray(seq.times, dtype=np.float64) - float(seq.times[0]),
                       seq.positions))
    n_frames = int(round(seconds * hz))
    streams = [_body_stream(frames, k, n_frames) for k in range(bodies)]
    out = []
    for _ in range(max(1, min(ctx.repeats, 3))):
        session = rec.new_session()
        c0 = time.process_time()
        for f in range(n_frames):
            for body, (ts, ps) in enumerate(streams):
                try:
                    session.push(body, float(ts[f]), ps[f])
                except ValueError:
                    pass
        session.flush(float(max(ts[-1] for ts, _ in streams)) + 1.0)
        out.append((time.process_time() - c0) / (n_frames / hz))
    return out


def _body_stream(frames: list, start: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` frames of the sequences from ``start`` on, back to back: (times, positions).

    Times advance by each sequence's own frame steps (1 s between sequences), so the
    model sees the frame rate it was trained at.
    """
    ts, ps, t0 = [], [], 0.0
    k = start
    while sum(len(t) for t in ts) < n:
        t, p = frames[k % len(frames)]
        ts.append(t + t0)
        ps.append(p)
        t0 += float(t[-1]) + 1.0
        k += 1
    return np.concatenate(ts)[:n], np.concatenate(ps)[:n]
