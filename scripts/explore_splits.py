"""Run splitting on streams without rest, on the development split.

Fits the default online model on the development-train subjects (once: the model file is
kept under ``out/``), then replays the development-test subjects' clips as continuous
streams (gap 0, random 0-2 s, 1 s) through live sessions with and without the run split
(``segmentation.split``) and prints the stream detection of each. The reported test subjects
are never read.

    python scripts/explore_splits.py kard: [KEY=VALUE ...]

``KEY=V1,V2``: session settings to compare with the model's own, one session per value,
e.g. ``split_level=0,-0.5,nan`` (``nan``: no split).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from _development import development_data

from mhstp_ros.core.skeleton import Dataset
from mhstp_ros.evaluation.online_reports import format_streams
from mhstp_ros.evaluation.stream_detection import StreamResult, build_test_streams
from mhstp_ros.online.recognizer import OnlineRecognizer

GAPS: tuple = (0.0, (0.0, 2.0), 1.0)


def dev_model(spec: str, fit) -> OnlineRecognizer:
    """The default model of the development-train subjects (read back when saved)."""
    path = Path('out') / f'dev_{spec.rstrip(":").replace("/", "_")}.npz'
    if path.exists():
        return OnlineRecognizer.load(path)
    rec = OnlineRecognizer().fit(fit)
    path.parent.mkdir(exist_ok=True)
    rec.save(path)
    return rec


def replay(rec: OnlineRecognizer, streams, overrides: dict, cache: dict) -> StreamResult:
    """Detection of ``rec`` on ``streams`` with session ``overrides``."""
    res = StreamResult('dev', rec.config.mode)
    for k, st in enumerate(streams):
        if k not in cache:
            wins, _, _ = rec.sample_windows(st.sequence.times, st.sequence.positions)
            vecs = np.stack([rec.window_vector(w.raw) for w in wins])
            cache[k] = (wins, vecs, rec.neutral_scores(vecs))
        wins, vecs, scores = cache[k]
        session = rec.new_session(**overrides)
        out = []
        for w, v, sc in zip(wins, vecs, scores, strict=True):
            out += session.push_window(0, w, v, score=sc)
        out += session.flush(float(st.sequence.times[-1]))
        res.add(out, st.truth, np.zeros(len(st.sequence)))
    return res


def main(argv: list[str]) -> int:
    spec = argv[0] if argv else 'kard:'
    variants = [{}]
    for item in argv[1:]:
        key, values = item.split('=', 1)
        variants = [{**v, key: float(x) if key == 'split_level' else int(x)}
                    for v in variants for x in values.split(',')]
    fit, test = development_data(spec)
    rec = dev_model(spec, fit)
    print('model rules:', {k: rec.train_info_.get(k) for k in
                           ('n_edge', 'confirm_windows', 'min_run_windows', 'split_level')})
    ds = Dataset(spec, test, {}, 30.0)
    for gap in GAPS:
        streams = build_test_streams(ds, range(len(test)), gap_s=gap, seed=0)
        cache: dict = {}
        for ov in variants:
            res = replay(rec, streams, ov, cache)
            print(f'--- gap {gap} session {ov or "as the model"}')
            print(format_streams([res]))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
