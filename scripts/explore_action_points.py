"""Training extents of action points (``points.lead_s`` / ``points.tail_s``), development split.

Only the development subjects of a point-annotated dataset are read (MSRC-12: fit on 04 19
21, score on 08 24; the reported cross-subject test subjects are never read). For each
candidate ``LEAD/TAIL`` (seconds; ``inf`` lead: back to the previous repetition) the whole
online model (default preset otherwise) is fitted on the development-train subjects and
the development-test subjects' recordings are replayed frame by frame: action-point F1 at
0.25 / 0.5 / 1 / 2 s, counting (decisions / true repetitions) and the latency to the point.
``rules=N_EDGE/CONFIRM/MIN_RUN`` fixes the run segmentation instead of calibrating it on
inner folds (several times faster; the same rules for every candidate).
``set=KEY=VALUE``: a config override for every candidate (as ``--set``).

    python scripts/explore_action_points.py /path/to/MSRC-12 rules=2/2/2 1.5/0.25 inf/0.25
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time

from _development import development_data

from mhstp_ros.configuration import apply_overrides
from mhstp_ros.core.skeleton import Dataset
from mhstp_ros.evaluation.stream_detection import (
    TOLERANCES_S,
    StreamResult,
    build_test_streams,
    run_stream,
)
from mhstp_ros.online.config import OnlineConfig, PointsConfig
from mhstp_ros.online.recognizer import OnlineRecognizer

DEFAULT_CANDIDATES = ('1.5/0.25', 'inf/0.25', '1/0.25', '1.5/0.5')


def main(argv: list[str]) -> int:
    spec = argv[0] if argv else '../shared/datasets/MSRC-12'
    rules = [a for a in argv[1:] if a.startswith('rules=')]
    sets = [a[len('set='):] for a in argv[1:] if a.startswith('set=')]
    candidates = [a for a in argv[1:] if not a.startswith(('rules=', 'set='))] \
        or list(DEFAULT_CANDIDATES)
    base = apply_overrides(OnlineConfig(), sets)
    if rules:
        edge, confirm, min_run = (int(v) for v in rules[-1][len('rules='):].split('/'))
        base.segmentation = dataclasses.replace(
            base.segmentation, n_edge=edge, confirm_windows=confirm, min_run_windows=min_run,
            n_edge_candidates=(), confirm_candidates=(), min_run_candidates=())
    fit, test = development_data(spec)
    test_ds = Dataset('dev-test', test)
    for cand in candidates:
        lead, tail = (float(v) for v in cand.split('/'))
        cfg = dataclasses.replace(base, points=PointsConfig(lead, tail))
        t0 = time.perf_counter()
        rec = OnlineRecognizer(cfg).fit(fit)
        t_fit = time.perf_counter() - t0
        res = StreamResult(cand, cfg.mode)
        for stream in build_test_streams(test_ds, range(len(test)), gap_s=0.0, seed=0):
            decisions, cost, _ = run_stream(rec, stream)
            res.add(decisions, stream.truth, cost)
        f1 = '  '.join(f'{"inf" if math.isinf(t) else f"{t:g}s"} {res.macro(t)["f1"]:.3f}'
                       for t in TOLERANCES_S)
        q = res.latency_quantiles()
        c = res.counting()
        seg = rec.segmenter_
        print(f'lead/tail {cand}: F1 {f1}; counting {c["ratio"]:.3f} '
              f'({100 * c["within_10pct"]:.0f} % of {c["streams"]:.0f} streams within 10 %); '
              f'latency p05/p50/p95 {q["p05"]:+.2f} {q["p50"]:+.2f} {q["p95"]:+.2f} s; '
              f'segmentation {seg.n_edge_}/{seg.confirm_windows_}/{seg.min_run_windows_}; '
              f'fit {t_fit:.0f} s, total {time.perf_counter() - t0:.0f} s', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
