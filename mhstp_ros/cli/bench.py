"""``mhstp bench``: median timings of the pipeline's hot paths on real sequences.

A small registry: each benchmark is a :class:`Benchmark` whose ``run(ctx)`` returns timing
samples (in ``unit``); the command prints their median and 99th percentile, the median as a
ratio to a reference measured in the same run on the same data (:data:`REFERENCES`), and
PASS/MISS of that ratio against the benchmark's ratio target, so the verdict holds on a
faster or slower machine; the absolute figures and the thesis' are printed beside it. The
timed functions live in the layers they measure (:mod:`mhstp_ros.evaluation.benchmarks` for
the recognisers); only this module registers them, so no core module imports the CLI.

``ctx`` is a :class:`BenchContext`: the dataset's sequences (``ctx.sequences()``), learned
bone lengths, repeat count and a seeded RNG.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mhstp_ros.core.mhstp import MHSTPConfig, MHSTPStream, direction_grid, full_mhstp
from mhstp_ros.core.normalization import learn_bone_lengths
from mhstp_ros.core.skeleton import JOINT_INDEX
from mhstp_ros.errors import ConfigError, DataError
from mhstp_ros.io.datasets import load_dataset


@dataclass
class Benchmark:
    """One timed operation.

    Attributes:
        name: dotted id, e.g. ``mhstp.stream.10``.
        run: ``run(ctx) -> sequence of timing samples`` in ``unit``; the median is reported.
        unit: unit of the samples, e.g. ``'ms/frame'``.
        target: the goal in ``unit`` on the development machine; judged as the ratio
            :attr:`ratio_target` (an absolute figure does not hold on another machine).
        thesis: the thesis' figure for the same operation, as text.
        description: one line saying what is timed.
        reference: key of :data:`REFERENCES` the median is divided by (``None``: no ratio);
            PASS when ``median * ms_per_unit / reference median`` is <= :attr:`ratio_target`.
        ms_per_unit: milliseconds per ``unit`` (1000 for seconds), so the ratio is unitless
            against the references' milliseconds.
    """

    name: str
    run: Callable[[BenchContext], list[float]]
    unit: str = 'ms/frame'
    target: float | None = None
    thesis: str = ''
    description: str = ''
    reference: str | None = None
    ms_per_unit: float = 1.0

    @property
    def ratio_target(self) -> float | None:
        """``target`` in reference units of the development machine (:data:`DEV_REFERENCE_MS`).

        PASS/MISS is judged on this ratio, so a machine that is faster or slower as a whole
        gets the verdict the development machine gets.
        """
        if self.target is None or self.reference is None:
            return None
        return float(self.target) * float(self.ms_per_unit) / DEV_REFERENCE_MS[self.reference]


REGISTRY: dict[str, Benchmark] = {}

#: Median of each reference on the idle development machine (AMD EPYC, 2 cores, load
#: average under 1; the median of three ``mhstp bench`` runs in docs/results.md "Speed"):
#: the absolute targets are goals for that machine, so each target in these units is its
#: ratio target. A reference taken on a loaded machine is slower, which would tighten every
#: ratio target by the load factor.
DEV_REFERENCE_MS: dict[str, float] = {'ref.frame': 0.0171, 'ref.dense': 50.5}

#: The yardsticks of the ratios, measured in every run on the same data: key ->
#: (timing function in ms, description).
REFERENCES: dict[str, tuple[Callable[[BenchContext], list[float]], str]] = {}


def ratio(median: float, ms_per_unit: float, reference_ms: float) -> float:
    """``median`` (in a unit of ``ms_per_unit`` milliseconds) over a reference in ms."""
    if not (np.isfinite(reference_ms) and reference_ms > 0):
        return float('nan')
    return float(median) * float(ms_per_unit) / float(reference_ms)


def verdict(value: float, target: float | None) -> str:
    """``'PASS'`` when ``value <= target``, else ``'MISS'`` (NaN too); ``''`` without target."""
    if target is None:
        return ''
    return 'PASS' if value <= target else 'MISS'


def cpu_model() -> str:
    """The CPU model (``/proc/cpuinfo``, else :func:`platform.processor`) and core count."""
    import os
    import platform

    name = ''
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as f:
            for line in f:
                if line.lower().startswith('model name'):
                    name = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    name = name or platform.processor() or platform.machine() or 'unknown CPU'
    return f'{name}, {os.cpu_count() or 1} cores'


def add_benchmark(bench: Benchmark) -> None:
    """Add (or replace) a benchmark in :data:`REGISTRY`."""
    REGISTRY[bench.name] = bench


@dataclass
class BenchContext:
    """What benchmarks run on: real sequences (or labelled synthetic ones as a fallback)."""

    spec: str = 'msr3d:'
    max_sequences: int = 120
    repeats: int = 3
    seed: int = 0
    _cache: dict = field(default_factory=dict)

    def dataset(self):
        """The loaded dataset (``None`` when ``synthetic``)."""
        if 'dataset' not in self._cache:
            if self.spec == 'synthetic':
                self._cache['dataset'] = None
            else:
                self._cache['dataset'] = load_dataset(self.spec)
        return self._cache['dataset']

    @property
    def source(self) -> str:
        """Human-readable description of the data."""
        ds = self.dataset()
        seqs = self.sequences()
        frames = sum(len(p) for p in seqs)
        name = 'SYNTHETIC waving body (no dataset)' if ds is None else f'{ds.name} ({self.spec})'
        return f'{name}: {len(seqs)} sequences, {frames} frames'

    def samples(self) -> list:
        """Up to ``max_sequences`` samples, evenly spread over the dataset (empty if synthetic)."""
        if 'samples' not in self._cache:
            ds = self.dataset()
            if ds is None:
                self._cache['samples'] = []
            else:
                n = len(ds.samples)
                idx = np.unique(np.linspace(0, n - 1, min(n, self.max_sequences)).astype(int))
                self._cache['samples'] = [ds.samples[i] for i in idx]
        return self._cache['samples']

    def sequences(self) -> list[np.ndarray]:
        """(F, 20, 3) positions of the benchmark sequences."""
        if 'sequences' not in self._cache:
            samples = self.samples()
            if samples:
                seqs = [s.segment().positions for s in samples]
            else:
                n = min(30, self.max_sequences)
                seqs = [_synthetic(40 + 10 * (i % 5), i) for i in range(n)]
            self._cache['sequences'] = [p for p in seqs if len(p) > 0]
        return self._cache['sequences']

    def bone_lengths(self) -> np.ndarray:
        """Bone lengths learned from the benchmark sequences."""
        if 'bones' not in self._cache:
            self._cache['bones'] = learn_bone_lengths(self.sequences())
        return self._cache['bones']


def _synthetic(n_frames: int, seed: int) -> np.ndarray:
    """A standing body waving its right arm (SYNTHETIC, only when no dataset is available)."""
    rng = np.random.default_rng(seed)
    rest = np.zeros((20, 3))
    rest[:, 2] = np.linspace(-0.9, 0.65, 20)
    rest[:, 1] = np.where(np.arange(20) % 2, 0.15, -0.15)
    pos = np.repeat(rest[None], n_frames, axis=0)
    ang = np.sin(np.arange(n_frames) / 3.0)
    for j, r in ((JOINT_INDEX['elbow_right'], 0.27), (JOINT_INDEX['hand_right'], 0.6)):
        pos[:, j] = [0.0, -0.2, 0.42] + r * np.stack([0 * ang, -np.sin(ang), np.cos(ang)], 1)
    pos += rng.normal(scale=0.005, size=pos.shape) + [2.5, 0.0, 1.0]
    return pos


# ----------------------------------------------------------------------------- MH-STP entries

THESIS_MHSTP = '~2 ms/frame (Matlab, 10^3x3)'
THESIS_MHSTP_20 = '2-9 ms/frame (Matlab, 10^3-30^3)'


def _batch(cells: int, directions: bool = False) -> Callable[[BenchContext], list[float]]:
    def run(ctx: BenchContext) -> list[float]:
        cfg = MHSTPConfig(cells=cells)
        if directions:
            cfg = direction_grid(cfg, cells=cells)
        bones = ctx.bone_lengths()
        samples = []
        for pos in ctx.sequences():
            full_mhstp(pos, cfg, bone_lengths=bones)  # warm caches (layouts)
            times = []
            for _ in range(ctx.repeats):
                t0 = time.perf_counter()
                full_mhstp(pos, cfg, bone_lengths=bones)
                times.append(time.perf_counter() - t0)
            samples.append(float(np.median(times)) * 1e3 / len(pos))
        return samples
    return run


def _stream(cells: int) -> Callable[[BenchContext], list[float]]:
    def run(ctx: BenchContext) -> list[float]:
        cfg = MHSTPConfig(cells=cells)
        bones = ctx.bone_lengths()
        samples = []
        fps = 15.0
        for _ in range(ctx.repeats):
            for pos in ctx.sequences():
                stream = MHSTPStream(cfg, window=5, bone_lengths=bones)
                for f in range(len(pos)):
                    t0 = time.perf_counter()
                    stream.push(f / fps, pos[f])
                    samples.append((time.perf_counter() - t0) * 1e3)
        return samples
    return run


def _windows(batch: bool) -> Callable[[BenchContext], list[float]]:
    """Milliseconds per frame of the online windows of whole recordings (training's first step)."""
    def run(ctx: BenchContext) -> list[float]:
        from mhstp_ros.online.windows import WindowStage

        stage = WindowStage().fit(ctx.sequences())
        call = stage.sample_windows if batch else stage.stream_windows
        samples = []
        for pos in ctx.sequences():
            times = np.arange(len(pos)) / 15.0
            call(times, pos)  # warm caches (layouts)
            spent = []
            for _ in range(ctx.repeats):
                t0 = time.perf_counter()
                call(times, pos)
                spent.append(time.perf_counter() - t0)
            samples.append(float(np.median(spent)) * 1e3 / len(pos))
        return samples
    return run


#: Reference keys (see :data:`REFERENCES`).
FRAME_REF, DENSE_REF = 'ref.frame', 'ref.dense'


def register_benchmarks(add: Callable[[Benchmark], None]) -> None:
    """Every benchmark of ``mhstp bench``: MH-STP construction, offline and online recognisers.

    Each target is judged as a ratio (:attr:`Benchmark.ratio_target`); ``online.core.16``'s
    goal is one core (below 1 CPU second per second of stream) on the development machine.
    The stage-2 decision cost is reported without a target.
    """
    from mhstp_ros.evaluation import benchmarks as rec

    REFERENCES[FRAME_REF] = (
        rec.reference_frame,
        'naive per-frame MH-STP (thesis 4.1.1 update, plain numpy, 10^3x3, joints only), '
        'ms/frame')
    REFERENCES[DENSE_REF] = (
        rec.reference_dense,
        'Gram-matrix PCA (x @ x.T, eigh) of the centred thesis MH-STPs of every dataset '
        'sample (numpy BLAS/LAPACK), ms')
    for cells, thesis in ((10, THESIS_MHSTP), (20, THESIS_MHSTP_20)):
        add(Benchmark(
            f'mhstp.stream.{cells}', _stream(cells), 'ms/frame', 0.2, thesis,
            f'MHSTPStream.push per frame, {cells}^3 grid, joints + bone points + inter-frame',
            FRAME_REF))
        add(Benchmark(
            f'mhstp.batch.{cells}', _batch(cells), 'ms/frame', 0.05, thesis,
            f'full_mhstp of a whole sequence / frames, {cells}^3x3 grid, same points',
            FRAME_REF))
    add(Benchmark(
        'mhstp.batch.direction', _batch(10, directions=True), 'ms/frame', 0.05, 'n/a (ours)',
        'full_mhstp / frames of the motion-direction grid (direction_grid: arms, 6 x 10^3 x 3)',
        FRAME_REF))
    for batch in (True, False):
        add(Benchmark(
            f'online.windows.{"batch" if batch else "stream"}', _windows(batch), 'ms/frame',
            None, '-',
            'WindowStage.sample_windows of a whole recording, per frame (30^3 windows; '
            + ('the batch engine' if batch else 'streamed frame by frame, stream_windows')
            + ')', FRAME_REF))
    add(Benchmark(
        'offline.ocl_fit.full', rec.bench_offline_fit, 's', 1.0,
        '~0.5 s (Matlab, 600 samples, 10^3x3; thesis Fig. 42)',
        'OrthogonalClassLearning(40).fit on the MH-STPs of every sample of the dataset '
        '(MSR: all 557), 10x10x10x3', DENSE_REF, 1000.0))
    add(Benchmark(
        'offline.classify.sample', rec.bench_offline_classify, 'ms/sample', 1.0,
        'thesis Fig. 43 (Matlab)',
        'reduce (OCL 40) + mean-cosine classify one precomputed 10x10x10x3 MH-STP',
        FRAME_REF))
    add(Benchmark(
        'offline.frames.classify', rec.bench_frames_classify, 'ms/sample', 20.0,
        '-', 'frame-matching view: score one precomputed 48-instant row against a bank of '
        'every sample of the dataset (48 instants each, the same samples as ocl_fit)',
        DENSE_REF))
    add(Benchmark('online.push', rec.bench_push, 'ms/frame', 0.5,
                  'thesis reports no per-frame online figure',
                  'RecognitionSession.push per frame and body (MH-STP window, SVM, graph, '
                  'stage-2 decisions included), mean per sequence', FRAME_REF))
    add(Benchmark('online.push.early', rec.bench_push_early, 'ms/frame', None,
                  '-', 'online.push with the early warning on (default settings), every due '
                  'check of every open run scored (no class watched)',
                  FRAME_REF))
    add(Benchmark('online.stage2.decision', rec.bench_stage2_decision, 'ms/decision', None,
                  '-', 'one session call (push or flush) that returned a stage-2 decision '
                  '(full MH-STP of the run + batch recogniser) on the test runs (p50, p99)',
                  FRAME_REF))
    add(Benchmark(f'online.core.{rec.BODIES}', rec.bench_core_bodies, 'cpu s/s', 1.0,
                  'thesis: one body', f'whole online core, {rec.BODIES} bodies pushed in '
                  f'lockstep at {rec.STREAM_HZ:g} Hz: process CPU seconds per second of '
                  'stream (< 1: fits in one core)', FRAME_REF, 1000.0))


# ----------------------------------------------------------------------------- command


def _load() -> str:
    import os

    try:
        return ' '.join(f'{v:.2f}' for v in os.getloadavg())
    except (AttributeError, OSError):
        return 'unknown'


def load_registry() -> dict[str, Benchmark]:
    """The registry with every benchmark of :func:`register_benchmarks`."""
    if not REGISTRY:
        register_benchmarks(add_benchmark)
    return REGISTRY


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``bench`` verb (``mhstp bench`` times the core, ``mhstp bench ros`` the graph)."""
    p = subparsers.add_parser(
        'bench', help='median timings of MH-STP construction and other hot paths; '
                      '"bench ros": latency and throughput of the node graph',
        description='Time the registered benchmarks on real sequences and print medians '
                    'and 99th percentiles, each median as a ratio to a reference measured '
                    'in the same run on the same data, PASS/MISS of the ratio against its '
                    'target, the absolute goal and the thesis figure. The ratios hold on '
                    'faster or slower machines; timings of a loaded machine are higher. '
                    '"mhstp bench ros" instead measures the running node graph (see the '
                    'ros options).',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument('suite', nargs='?', choices=('core', 'ros'), default='core',
                   help='core: the pure hot paths; ros: the node graph over DDS')
    p.add_argument('--dataset', default=None, metavar='SPEC',
                   help="dataset spec (core: msr3d:, or 'synthetic' (labelled) when none is "
                        'available; ros: kard:, its test subjects are replayed)')
    p.add_argument('--sequences', type=int, default=120, help='sequences to time on')
    p.add_argument('--repeats', type=int, default=3, help='repeats per measurement')
    p.add_argument('--only', nargs='+', metavar='PREFIX',
                   help='run only benchmarks whose name starts with one of these')
    p.add_argument('--list', action='store_true', help='list the benchmarks and exit')
    p.add_argument('--json', metavar='OUT', help='also write the results as JSON')
    from mhstp_ros.cli.bench_ros import add_ros_options

    add_ros_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the benchmarks; exit code 0 (MISS is reported, not an error)."""
    if args.suite == 'ros':
        from mhstp_ros.cli.bench_ros import run_ros

        return run_ros(args)
    registry = load_registry()
    names = sorted(registry)
    if args.only:
        names = [n for n in names if any(n.startswith(p) for p in args.only)]
        if not names:
            raise ConfigError(f'no benchmark matches {args.only}; known: {", ".join(registry)}')
    if args.list:
        for n in names:
            print(f'{n:28s} {registry[n].description}')
        return 0
    if args.sequences < 1 or args.repeats < 1:
        raise ConfigError('--sequences and --repeats must be >= 1')
    ctx = BenchContext(spec=args.dataset or 'msr3d:', max_sequences=args.sequences,
                       repeats=args.repeats)
    try:
        source = ctx.source
    except DataError as exc:
        raise DataError(f'{exc} (use --dataset synthetic to time on synthetic data)') from None
    t0 = time.perf_counter()
    print(f'mhstp bench: {source}; {args.repeats} repeats; medians')
    print(f'cpu: {cpu_model()}; load average {_load()} (other work on the machine inflates '
          'the absolute figures more than the ratios)')
    refs = {}
    for key in sorted({registry[n].reference for n in names} - {None}):
        fn, what = REFERENCES[key]
        samples = np.asarray(fn(ctx), dtype=np.float64)
        refs[key] = float(np.median(samples)) if samples.size else float('nan')
        print(f'reference {key}: {refs[key]:.4f} ms  ({what})')
        sys.stdout.flush()
    header = (f'{"benchmark":23s} {"median":>9s} {"p99":>9s} {"unit":11s} {"x ref":>8s} '
              f'{"target":>8s}  {"result":6s} {"abs goal":>8s}  thesis')
    print(header)
    print('-' * len(header))
    results = []
    for n in names:
        b = registry[n]
        samples = np.asarray(b.run(ctx), dtype=np.float64)
        median = float(np.median(samples)) if samples.size else float('nan')
        mean = float(np.mean(samples)) if samples.size else float('nan')
        p99 = float(np.percentile(samples, 99)) if samples.size else float('nan')
        r = ratio(median, b.ms_per_unit, refs[b.reference]) if b.reference else float('nan')
        result = verdict(r, b.ratio_target) if samples.size else 'n/a'
        target = '' if b.ratio_target is None else f'<= {b.ratio_target:.3g}'
        goal = '' if b.target is None else f'<= {b.target:g}'
        print(f'{n:23s} {median:9.4f} {p99:9.4f} {b.unit:11s} {r:8.3g} {target:>8s}  '
              f'{result:6s} {goal:>8s}  {b.thesis}')
        sys.stdout.flush()
        results.append({'name': n, 'median': median, 'mean': mean, 'p99': p99,
                        'unit': b.unit, 'reference': b.reference,
                        'reference_ms': refs.get(b.reference), 'ratio': r,
                        'ratio_target': b.ratio_target, 'result': result or None,
                        'absolute_goal': b.target, 'thesis': b.thesis,
                        'n_samples': int(samples.size), 'description': b.description})
    print(f'took {time.perf_counter() - t0:.1f} s wall time')
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps({'source': source, 'repeats': args.repeats,
                                   'cpu': cpu_model(), 'references_ms': refs,
                                   'results': results}, indent=2) + '\n')
        print(f'wrote {out}')
    return 0
