"""Text tables and the ``--json`` document of ``mhstp eval online``.

Formats the results of :mod:`~mhstp_ros.evaluation.segmented`,
:mod:`~mhstp_ros.evaluation.stream_detection`, :mod:`~mhstp_ros.evaluation.novelty_rejection`
and :mod:`~mhstp_ros.evaluation.neutral_report`; the thesis' own figures are printed beside
ours where they are comparable.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence

import numpy as np

from mhstp_ros.evaluation.calibration import N_BINS, calibration_summary
from mhstp_ros.evaluation.neutral_report import NeutralReport
from mhstp_ros.evaluation.novelty_rejection import NoveltyResult
from mhstp_ros.evaluation.segmented import THESIS_LOSO_3B_ACCURACY, THESIS_ONLINE, SegmentedResult
from mhstp_ros.evaluation.stream_detection import TOLERANCES_S, StreamResult

__all__ = ['format_neutral', 'format_novelty', 'format_per_class', 'format_segmented',
           'format_streams', 'results_json']


def format_novelty(results: Sequence[NoveltyResult]) -> str:
    """Table of :func:`~mhstp_ros.evaluation.novelty_rejection.evaluate_novelty` results."""
    n = results[0].n_novel if results else 0
    lines = [f'novelty rejection ({n} random actions left out of each training split; the '
             "threshold is a quantile of the training clips' familiarity to other "
             "subjects' clips):",
             f'{"subset":6s} {"test":16s} {"AUROC":>6s} {"quantile":>8s} {"novel rejected":>15s} '
             f'{"known rejected":>15s} {"known accuracy":>15s} {"splits":>6s}']
    for r in results:
        x = r.summary()
        for i, (q, v) in enumerate(x['by_quantile'].items()):
            head = (f'{r.subset:6s} {r.test:16s} {x["auroc"]:6.3f}' if i == 0
                    else ' ' * 30)
            lines.append(f'{head} {q:8g} {v["novel_rejected"]:14.1f}% '
                         f'{v["known_rejected"]:14.1f}% {v["known_accuracy"]:14.1f}% '
                         f'{len(r.auroc):6d}')
    return '\n'.join(lines)


def format_neutral(reports: Sequence[NeutralReport], actions: Sequence[str] | None = None
                   ) -> str:
    """Thesis Figures 45-48 as text: % neutral from start to stop, per label method."""
    lines = []
    for r in reports:
        agree = ', '.join(f'{m} {v:.1f}%' for m, v in r.agreement.items())
        lines.append(f'labels={r.method}: SVM C={r.params["C"]:g} gamma={r.params["gamma"]:.3g}, '
                     f'training CV accuracy {r.cv_accuracy:.1f}%; {r.n_windows} test windows, '
                     f'agreement with {agree}')
        names = ['(all actions)'] + [a for a in (actions or sorted(r.profiles)) if a in
                                     r.profiles and a != '(all actions)']
        lines.append('  % neutral  ' + ' '.join(f'{n[:12]:>12}' for n in names))
        n_bins = len(r.profiles['(all actions)'])
        for b in range(n_bins):
            tag = 'start' if b == 0 else ('stop' if b == n_bins - 1 else '.')
            lines.append(f'  {tag:9}  ' + ' '.join(f'{r.profiles[n][b]:11.0f}%' for n in names))
    return '\n'.join(lines)


def _pct(v) -> str:
    return '   -  ' if v is None or (isinstance(v, float) and math.isnan(v)) else f'{v:5.1f}%'


def format_segmented(results: Sequence[SegmentedResult], protocol: str) -> str:
    """Thesis Table 9-17 style text table, thesis figures beside ours where comparable."""
    head = (f'{"subset":6} {"test":14} {"stage-1 miscls":>14} {"unknown/low":>12} '
            f'{"stage-2 miscls":>14} {"total error":>12} {"accuracy":>16} {"splits":>6}')
    lines = [head]
    for r in results:
        x = r.rates()
        lines.append(
            f'{r.subset:6} {r.test:14} {_pct(x["stage1_misclassified"]):>14} '
            f'{_pct(x["unknown_or_low_confidence"]):>12} {_pct(x["stage2_misclassified"]):>14} '
            f'{_pct(x["total_error"]):>12} {r.mean:7.2f} +- {r.std:5.2f} '
            f'{len(r.accuracies):6d}')
        ref = THESIS_ONLINE.get(r.mode, {}).get(r.test) if protocol == 'thesis' else None
        if protocol == 'cross-subject':
            ref = THESIS_ONLINE.get(r.mode, {}).get('Test 3')
        if ref:
            lines.append(f'{"":6} {"  thesis":14} {_pct(ref[0]):>14} {_pct(ref[1]):>12} '
                         f'{_pct(ref[2]):>14} {_pct(ref[3]):>12} {100 - ref[3]:7.2f}'
                         f'   (own 10-action dataset, Tables 9/12/14/17; '
                         f'Test 3 = 50% cross-subject)')
        if protocol == 'loso' and r.mode == '3b':
            lines.append(f'{"":6} {"  thesis":14} {"":>14} {"":>12} {"":>14} {"":>12} '
                         f'{THESIS_LOSO_3B_ACCURACY:7.2f}   (Table 19, 9 subjects)')
    return '\n'.join(lines)


def format_streams(results: Sequence[StreamResult]) -> str:
    """Stream detection summary: macro P/R/F1, F1 vs latency tolerance, latency, cost."""
    lines = []
    for r in results:
        m = r.macro()
        q = r.latency_quantiles()
        c = r.push_cost_us()
        lines.append(f'{r.test}: {r.n_truth} true instances, {r.n_decisions} decisions '
                     f'({r.n_unknown} unknown), {r.n_frames} frames')
        for k, n in Counter(r.detector_settings).items():
            lines.append(f'  point detector (chosen on inner folds of the training subjects): '
                         f'{k} in {n} split(s)')
        if r.split_levels and not r.detector_settings:
            levels = ', '.join('none' if math.isnan(v) else f'{v:g}' for v in r.split_levels)
            lines.append(f'  run split level (fitted per model): {levels}; {r.n_split} '
                         'decisions of split runs')
        lines.append(f'  macro precision {m["precision"]:.3f}  recall {m["recall"]:.3f}  '
                     f'F1 {m["f1"]:.3f}')
        lines.append('  F1 vs latency tolerance: ' + '  '.join(
            f'{"inf" if math.isinf(t) else f"{t:g}s"}: {r.macro(t)["f1"]:.3f}'
            for t in TOLERANCES_S))
        lines.append(f'  latency (decision - true end, or - action point) p05 '
                     f'{q["p05"]:+.2f} s  p50 {q["p50"]:+.2f} s  p95 {q["p95"]:+.2f} s')
        counting = r.counting()
        if counting:
            lines.append(f'  repetition counting on {counting["streams"]:.0f} action-point '
                         f'streams: detected / true {counting["ratio"]:.3f}, '
                         f'{100 * counting["within_10pct"]:.0f} % of streams within 10 %')
        dq = r.delay_quantiles()
        if r.decision_delays:                    # none with the point detector (no runs)
            lines.append(f'  decision delay after the run\'s last window p50 {dq["p50"]:.3f} s'
                         f'  p95 {dq["p95"]:.3f} s  max {dq["max"]:.3f} s')
        if c:
            lines.append(f'  session.push per frame: median {c["median"]:.0f} us  '
                         f'mean {c["mean"]:.0f} us  p99 {c["p99"]:.0f} us')
        lines += format_per_class(r)
    return '\n'.join(lines)


def format_per_class(r: StreamResult, tolerance: float = 1.0) -> list[str]:
    """Per-class table of one stream result.

    Columns: true instances, precision / recall / F1 at any latency, F1 within
    ``tolerance`` s and, on action-point streams, counting (decisions / true repetitions).
    """
    pc, within = r.per_class(), r.per_class(tolerance)
    by_class = (r.counting() or {}).get('by_class', {})
    width = max([len(k) for k in pc] + [5])
    head = (f'  {"class":{width}} {"true":>5} {"P":>6} {"R":>6} {"F1":>6} '
            f'{f"F1<={tolerance:g}s":>9}' + (f' {"count":>6}' if by_class else ''))
    lines = [head]
    for k, v in pc.items():
        count = f' {by_class[k]:6.2f}' if k in by_class else (' ' * 7 if by_class else '')
        lines.append(f'  {k:{width}} {v["support"]:5d} {v["precision"]:6.3f} '
                     f'{v["recall"]:6.3f} {v["f1"]:6.3f} {within[k]["f1"]:9.3f}{count}')
    return lines


def results_json(seg: Sequence[SegmentedResult], streams: Sequence[StreamResult],
                 protocol: str, params: dict, neutral: Sequence[NeutralReport] = (),
                 novelty: Sequence[NoveltyResult] = ()) -> dict:
    """The ``--json`` document (offline schema plus online fields)."""
    res = []
    for r in novelty:
        x = r.summary()
        res.append({'kind': 'novelty', 'subset': r.subset, 'test': r.test,
                    'n_novel_classes': r.n_novel, 'auroc_mean': x['auroc'],
                    'by_quantile': [{'quantile': q, 'novel_rejected_mean': v['novel_rejected'],
                                     'known_rejected_mean': v['known_rejected'],
                                     'known_accuracy_mean': v['known_accuracy']}
                                    for q, v in x['by_quantile'].items()],
                    'auroc': list(r.auroc), 'novel_labels': r.novel_labels,
                    'n_novel_test': int(np.sum(r.n_novel_test)),
                    'n_test': int(np.sum(r.n_novel_test) + np.sum(r.n_known_test))})
    for r in seg:
        x = r.rates()
        item = {'kind': 'segmented', 'subset': r.subset, 'test': r.test, 'mode': r.mode,
                'accuracy_mean': round(r.mean, 4), 'accuracy_std': round(r.std, 4),
                'n_test': int(np.sum(r.n_test)), 'n_splits': len(r.accuracies),
                'accuracies': [round(100 * a, 4) for a in r.accuracies],
                'unknown_rate': round(x['reported_unknown'], 4),
                'stage2_rate': round(x['stage2_rate'], 4),
                'stage1_misclassified': round(x['stage1_misclassified'], 4),
                'unknown_or_low_confidence': round(x['unknown_or_low_confidence'], 4),
                'stage2_misclassified': (None if math.isnan(x['stage2_misclassified'])
                                         else round(x['stage2_misclassified'], 4)),
                'total_error': round(x['total_error'], 4),
                'train_seconds_median': float(np.median(r.train_seconds)),
                'relative_thresholds': [None if math.isinf(t) else t for t in r.thresholds],
                'segmentation': list(r.segmentation),
                'seconds_per_test_sample': float(np.median(r.decide_seconds)),
                'calibration': {'n_bins': N_BINS, 'maps': list(r.confidence_maps),
                                **calibration_summary(r.confidences)}}
        key = r.test if protocol == 'thesis' else 'Test 3'
        ref = THESIS_ONLINE.get(r.mode, {}).get(key)
        if ref and protocol in ('thesis', 'cross-subject'):
            item['reference'] = {'thesis_stage1_misclassified': ref[0],
                                 'thesis_unknown': ref[1], 'thesis_stage2_misclassified': ref[2],
                                 'thesis_total_error': ref[3], 'dataset': 'thesis own'}
        res.append(item)
    for r in streams:
        m = r.macro()
        q = r.latency_quantiles()
        res.append({
            'kind': 'stream', 'test': r.test, 'mode': r.mode,
            'f1_mean': m['f1'], 'precision_mean': m['precision'], 'recall_mean': m['recall'],
            'f1_std_over_folds': float(np.std(r.fold_f1)) if r.fold_f1 else None,
            'latency_p50_s': q['p50'], 'latency_p95_s': q['p95'], 'latency_p05_s': q['p05'],
            'f1_vs_tolerance': {('inf' if math.isinf(t) else str(t)): r.macro(t)['f1']
                                for t in TOLERANCES_S},
            'decision_delay_s': r.delay_quantiles(),
            'n_truth': r.n_truth, 'n_decisions': r.n_decisions, 'n_unknown': r.n_unknown,
            'n_frames': r.n_frames, 'push_cost_us': r.push_cost_us(),
            'counting': r.counting() or None, 'per_class': r.per_class(),
            'split_levels': list(r.split_levels), 'n_split_decisions': r.n_split,
            'calibration': {'n_bins': N_BINS, **calibration_summary(
                r.confidences, groups=('published',))}})
    doc = {'protocol': protocol, 'results': _finite(res), 'params': params}
    if neutral:
        doc['neutral'] = _finite([{'labels': r.method, 'cv_accuracy': r.cv_accuracy,
                                   'params': r.params, 'agreement': r.agreement,
                                   'n_test_windows': r.n_windows,
                                   'profiles': {k: [float(x) for x in v]
                                                for k, v in r.profiles.items()}}
                                  for r in neutral])
    return doc


def _finite(x):
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
