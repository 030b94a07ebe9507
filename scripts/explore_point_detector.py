"""The sliding-window action-point detector (``detector.*``) on the development split.

Only the development subjects of a point-annotated dataset are read (MSRC-12: fit on 04 19
21, score on 08 24; the reported cross-subject test subjects are never read). The window
stage and the :class:`~mhstp_ros.online.point_detector.PointDetector` are fitted on the
development-train subjects (its candidates searched on their subject folds, as in a full
model), then every development-test recording is replayed window by window through the
live :class:`~mhstp_ros.online.point_detector.PointTracker`: action-point F1 at each
tolerance, counting and latency, the inner-fold table and the per-class figures.
``KEY=VALUE`` arguments are config overrides (as ``--set``, e.g.
``detector.history_candidates=[]``).

    python scripts/explore_point_detector.py /path/to/MSRC-12 [KEY=VALUE ...]
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from _development import development_data
from explore_repetitions import summary

from mhstp_ros.configuration import apply_overrides
from mhstp_ros.core.skeleton import Dataset
from mhstp_ros.evaluation.online_reports import format_streams
from mhstp_ros.evaluation.stream_detection import StreamResult, build_test_streams
from mhstp_ros.online.action_points import recording_key
from mhstp_ros.online.config import OnlineConfig
from mhstp_ros.online.point_detector import PointDetector
from mhstp_ros.online.windows import WindowStage


def main(argv: list[str]) -> int:
    spec = argv[0] if argv else '../shared/datasets/MSRC-12'
    cfg = apply_overrides(OnlineConfig(), ['detector.enabled=true', *argv[1:]]).validate()
    fit, test = development_data(spec)
    t0 = time.perf_counter()
    recordings = {recording_key(s): s.skeleton for s in fit}
    stage = WindowStage(cfg.windows, keep_frames=True).fit(
        [q.positions for q in recordings.values()])
    det = PointDetector(cfg.detector, int(cfg.windows.pool), cfg.random_state).fit(
        fit, stage, cfg.inner_folds)
    t_fit = time.perf_counter() - t0
    for row in det.selection_['candidates']:
        print('  inner folds:', ' '.join(f'{k} {v:g}' for k, v in row.items()))
    print(f'chosen: history {det.history_s_:g} s, threshold {det.threshold_:g}, refractory '
          f'{det.selection_["refractory"]:g} of the point spacing; fit {t_fit:.0f} s')
    res = StreamResult('dev', cfg.mode)
    t1 = time.perf_counter()
    n_windows = 0
    for st in build_test_streams(Dataset('dev-test', test), range(len(test)), gap_s=0.0,
                                 seed=0):
        wins, _, _ = stage.sample_windows(st.sequence.times, st.sequence.positions)
        tracker = det.new_tracker(stage)
        out = []
        for w in wins:
            out += tracker.push(0, w)
        n_windows += len(wins)
        res.add(out, st.truth, np.zeros(len(st.sequence)))
    per_window = (time.perf_counter() - t1) / max(n_windows, 1) * 1e3
    print(summary('detector', res) + f'; {per_window:.2f} ms per window (features, '
          'forest, peak)')
    print(format_streams([res]))
    return 0 if not math.isnan(res.macro()['f1']) else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
