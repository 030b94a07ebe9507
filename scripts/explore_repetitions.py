"""Cutting repetitions performed in a row without rest, on the development split.

Fits the default online model on the development-train subjects of a point-annotated
dataset (MSRC-12: 04 19 21; kept under ``out/``), replays the development-test subjects'
recordings (08 24) once through the window stage, then replays the cached windows through
live sessions whose run splitter differs: the model's own (neutral-score dips), none, or a
:class:`~mhstp_ros.online.run_split.MotionSplitter` (motion minima). Prints action-point F1
at each tolerance, counting and latency per variant. The reported test subjects are never
read.

    python scripts/explore_repetitions.py /path/to/MSRC-12 motion=0.1/2/2/2,0.15/2/2/6 [gap=0]

``motion=SPEED/MIN_PART/SETTLE/MIN_BEFORE[/both],...``: motion splitters to compare
(``max_speed`` m/s; ``both``: cut where it or the model's own splitter would);
``model=KEY``: the development model file ``out/dev_KEY.npz`` (fitted when missing);
with an interval dataset (e.g. ``kard:``) the test clips become streams with ``gap`` s
between them.
"""

from __future__ import annotations

import math
import sys
from collections import Counter

import numpy as np
from _development import development_data
from explore_splits import dev_model

from mhstp_ros.core.skeleton import Dataset
from mhstp_ros.evaluation.online_reports import format_streams
from mhstp_ros.evaluation.stream_detection import TOLERANCES_S, StreamResult, build_test_streams
from mhstp_ros.online.recognizer import OnlineRecognizer
from mhstp_ros.online.run_split import MotionSplitter


class EitherSplitter:
    """Cut where either of two splitters would (marks: pairs)."""

    def __init__(self, a, b):
        self.a, self.b = a, b

    def mark_window(self, win, vec, score=None):
        return (self.a.mark_window(win, vec, score), self.b.mark_window(win, vec, score))

    def split_point(self, marks, kept):
        cuts = [c for c in (self.a.split_point([m[0] for m in marks], kept),
                            self.b.split_point([m[1] for m in marks], kept)) if c is not None]
        return min(cuts) if cuts else None


def session(rec: OnlineRecognizer, variant: tuple | None | str):
    """A session with the model's splitter (``'model'``), none (``None``) or a motion one.

    A motion variant with a fifth entry (``both``) cuts where either the model's splitter
    or the motion one would.
    """
    if variant == 'model':
        return rec.new_session()
    s = rec.new_session(split_level=math.nan)
    if variant is not None:
        speed, min_part, settle, before = variant[:4]
        motion = MotionSplitter(max_speed=speed, min_part=min_part, settle=settle,
                                min_before=before)
        if len(variant) > 4:
            motion = EitherSplitter(rec.new_tracker().splitter, motion)
        s.segments.tracker.splitter = motion
    return s


def summary(name: str, res: StreamResult) -> str:
    f1 = '  '.join(f'{"inf" if math.isinf(t) else f"{t:g}s"} {res.macro(t)["f1"]:.3f}'
                   for t in TOLERANCES_S)
    q = res.latency_quantiles()
    c = res.counting()
    count = (f'; counting {c["ratio"]:.3f} ({100 * c["within_10pct"]:.0f} % of '
             f'{c["streams"]:.0f} within 10 %)') if c else ''
    return (f'{name}: F1 {f1}{count}; latency p05/p50/p95 {q["p05"]:+.2f} {q["p50"]:+.2f} '
            f'{q["p95"]:+.2f} s; {res.n_split} split decisions of {res.n_decisions}')


def main(argv: list[str]) -> int:
    spec = argv[0] if argv else '../shared/datasets/MSRC-12'
    opts = dict(a.split('=', 1) for a in argv[1:])
    variants: list = ['model', None]
    for item in opts.get('motion', '').split(','):
        if item:
            v, m, s, b, *both = item.split('/')
            variants.append((float(v), int(m), int(s), int(b), *both))
    fit, test = development_data(spec)
    rec = dev_model(opts.get('model', spec), fit)     # model=KEY: out/dev_KEY.npz
    print('model rules:', {k: rec.train_info_.get(k) for k in
                           ('n_edge', 'confirm_windows', 'min_run_windows', 'split_level')})
    streams = build_test_streams(Dataset('dev-test', test), range(len(test)),
                                 gap_s=float(opts.get('gap', 0)), seed=0)
    cache = []
    for st in streams:
        wins, _, _ = rec.sample_windows(st.sequence.times, st.sequence.positions)
        vecs = np.stack([rec.window_vector(w.raw) for w in wins])
        cache.append((wins, vecs, rec.neutral_scores(vecs)))
    for var in variants:
        res = StreamResult(str(var), rec.config.mode)
        said: dict = {}
        for st, (wins, vecs, scores) in zip(streams, cache, strict=True):
            s = session(rec, var)
            out = []
            for w, v, sc in zip(wins, vecs, scores, strict=True):
                out += s.push_window(0, w, v, score=sc)
            out += s.flush(float(st.sequence.times[-1]))
            res.add(out, st.truth, np.zeros(len(st.sequence)))
            for lab in {t[0] for t in st.truth}:
                got = said.setdefault(lab, Counter())
                got.update(d.label for d in out)
                got['(true)'] += sum(t[0] == lab for t in st.truth)
        name = var if isinstance(var, str) else 'no split' if var is None else \
            'motion {:g}/{}/{}/{}'.format(*var) + (' or the model split' if len(var) > 4
                                                   else '')
        print(summary(name, res), flush=True)
        if 'classes' in opts:
            print(format_streams([res]))
            for lab, got in sorted(said.items()):
                print(f'  {lab}: decided as', dict(got.most_common(5)))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
