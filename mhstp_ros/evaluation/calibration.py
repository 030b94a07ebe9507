"""How well the published confidence matches how often decisions are right.

For decisions on held-out test subjects with known truth: the expected calibration error
(ECE, Naeini et al. 2015; Guo et al. 2017) over :data:`N_BINS` equal-width confidence bins,

    ECE = sum over bins b of (n_b / n) * |accuracy_b - mean confidence_b|,

and a reliability diagram (accuracy per bin against its mean confidence; the diagonal is a
calibrated confidence). Reported for stage 1, stage 2 and every published decision
(:class:`ConfidenceRecords`), before (each stage's training-fit softmax) and after
calibration (the published ``confidence``), from the run classifier's
:attr:`~mhstp_ros.online.classification.RunClassifier.trace`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from mhstp_ros.online.confidence import RunConfidence
from mhstp_ros.online.decision import UNKNOWN, Decision

__all__ = ['GROUPS', 'N_BINS', 'ConfidenceRecords', 'calibration_summary',
           'expected_calibration_error', 'format_calibration', 'reliability_bins',
           'render_reliability']

#: Equal-width confidence bins of the ECE and the reliability diagram.
N_BINS = 15
#: The decision groups reported (:class:`ConfidenceRecords`).
GROUPS: tuple[str, ...] = ('stage 1', 'stage 2', 'published')


def reliability_bins(confidence: np.ndarray, correct: np.ndarray, n_bins: int = N_BINS
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(count, mean confidence, accuracy)`` per equal-width bin of [0, 1] (``n_bins``,).

    Bin ``b`` holds confidences in ``[b / n_bins, (b + 1) / n_bins)``, the last one also
    1.0. Empty bins have count 0 and ``nan`` means.
    """
    conf = np.asarray(confidence, dtype=np.float64).reshape(-1)
    right = np.asarray(correct, dtype=np.float64).reshape(-1)
    if conf.shape != right.shape:
        raise ValueError(f'{conf.size} confidences but {right.size} outcomes')
    if conf.size and not (np.all(conf >= 0.0) and np.all(conf <= 1.0)):
        raise ValueError('confidences must be in [0, 1]')
    idx = np.minimum((conf * n_bins).astype(np.intp), n_bins - 1)
    count = np.bincount(idx, minlength=n_bins).astype(np.float64)
    with np.errstate(invalid='ignore', divide='ignore'):
        mean_conf = np.bincount(idx, conf, minlength=n_bins) / count
        accuracy = np.bincount(idx, right, minlength=n_bins) / count
    return count, mean_conf, accuracy


def expected_calibration_error(confidence: np.ndarray, correct: np.ndarray,
                               n_bins: int = N_BINS) -> float:
    """ECE of ``confidence`` against the outcomes ``correct`` (``nan`` with none)."""
    count, mean_conf, accuracy = reliability_bins(confidence, correct, n_bins)
    n = count.sum()
    if n == 0:
        return float('nan')
    used = count > 0
    return float(np.sum(count[used] / n * np.abs(accuracy[used] - mean_conf[used])))


class ConfidenceRecords:
    """Per group of :data:`GROUPS`: each decision's confidence before and after, and outcome.

    * ``stage 1``: every run stage 1 found a label for, published or not (routing may send
      it to stage 2), with stage 1's confidence in that label;
    * ``stage 2``: every run stage 2 decided;
    * ``published``: every published decision with a class label (novelty-rejected runs
      claim no class and are left out).
    """

    def __init__(self) -> None:
        self.groups: dict[str, tuple[list[float], list[float], list[bool]]] = {
            name: ([], [], []) for name in GROUPS}

    def _put(self, name: str, before: float, after: float, right: bool) -> None:
        b, a, c = self.groups[name]
        b.append(float(before))
        a.append(float(after))
        c.append(bool(right))

    def add(self, runs: Iterable[RunConfidence], truth: Iterable[str]) -> None:
        """Record the :class:`RunConfidence` of decided runs against their true labels."""
        for r, y in zip(runs, truth, strict=True):
            if r.stage1_label != UNKNOWN:
                self._put('stage 1', r.stage1_before, r.stage1_after, r.stage1_label == y)
            if r.stage2_label:
                self._put('stage 2', r.stage2_before, r.stage2_after, r.stage2_label == y)
            if r.stage in (1, 2):
                before, after = ((r.stage1_before, r.stage1_after) if r.stage == 1
                                 else (r.stage2_before, r.stage2_after))
                self._put('published', before, after, r.label == y)

    def add_published(self, decisions: Sequence[Decision], right: Sequence[bool],
                      runs: Sequence[RunConfidence] | None = None) -> None:
        """Record published decisions whose outcome is known (e.g. matched in a stream).

        ``runs``: the classifier's trace of the same decisions, one each in order, for the
        confidence before calibration (``nan`` when it is not given or does not line up).
        """
        aligned = runs is not None and len(runs) == len(decisions) and all(
            r.label == d.label for r, d in zip(runs, decisions, strict=True))
        for i, (d, ok) in enumerate(zip(decisions, right, strict=True)):
            if d.label == UNKNOWN:
                continue
            before = math.nan
            if aligned:
                r = runs[i]
                before = r.stage1_before if r.stage == 1 else r.stage2_before
            self._put('published', before, d.confidence, ok)

    def extend(self, other: ConfidenceRecords) -> None:
        """Append ``other``'s records."""
        for name, lists in other.groups.items():
            for mine, theirs in zip(self.groups[name], lists, strict=True):
                mine.extend(theirs)

    def group(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(before, after, correct)`` arrays of group ``name``."""
        b, a, c = self.groups[name]
        return (np.asarray(b, dtype=np.float64), np.asarray(a, dtype=np.float64),
                np.asarray(c, dtype=bool))


def calibration_summary(records: ConfidenceRecords, n_bins: int = N_BINS,
                        groups: Sequence[str] = GROUPS) -> dict:
    """Per group (of :data:`GROUPS`): decisions, accuracy, mean confidence and ECE, both ways."""
    out = {}
    for name in groups:
        before, after, right = records.group(name)
        ok = np.isfinite(before)
        out[name] = {
            'n': int(right.size),
            'accuracy': float(right.mean()) if right.size else float('nan'),
            'mean_confidence_before': float(before[ok].mean()) if ok.any() else float('nan'),
            'mean_confidence_after': float(after.mean()) if after.size else float('nan'),
            'ece_before': expected_calibration_error(before[ok], right[ok], n_bins),
            'ece_after': expected_calibration_error(after, right, n_bins),
        }
    return out


def format_calibration(summary: dict, n_bins: int = N_BINS,
                       what: str = 'held-out test samples') -> str:
    """Text table of :func:`calibration_summary`."""
    lines = [f'confidence calibration ({what}; ECE over {n_bins} equal-width '
             'bins; before = training-fit softmax, after = published):',
             f'  {"decisions":<10} {"n":>5} {"accuracy":>8} {"mean conf before":>16} '
             f'{"after":>6} {"ECE before":>10} {"after":>6}']
    for name, x in summary.items():
        lines.append(f'  {name:<10} {x["n"]:>5} {x["accuracy"]:>8.3f} '
                     f'{x["mean_confidence_before"]:>16.3f} {x["mean_confidence_after"]:>6.3f} '
                     f'{x["ece_before"]:>10.3f} {x["ece_after"]:>6.3f}')
    return '\n'.join(lines)


def render_reliability(records: ConfidenceRecords, path: str | Path, title: str = '', *,
                       n_bins: int = N_BINS, dpi: int = 80) -> Path:
    """Write a reliability-diagram PNG: one panel per group, before and after calibration.

    Each panel plots the accuracy of every non-empty bin against its mean confidence
    (marker area ~ decisions in the bin) with the diagonal of a calibrated confidence.
    """
    from mhstp_ros.evaluation.plots import pyplot, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, len(GROUPS), figsize=(3.2 * len(GROUPS), 3.4),
                             squeeze=False)
    for ax, name in zip(axes[0], GROUPS, strict=True):
        before, after, right = records.group(name)
        ax.plot([0, 1], [0, 1], color='0.6', lw=1, ls='--')
        for conf, colour, what in ((before, 'tab:red', 'before'), (after, 'tab:blue', 'after')):
            ok = np.isfinite(conf)
            count, mean_conf, acc = reliability_bins(conf[ok], right[ok], n_bins)
            used = count > 0
            ece = expected_calibration_error(conf[ok], right[ok], n_bins)
            ax.plot(mean_conf[used], acc[used], color=colour, lw=1)
            ax.scatter(mean_conf[used], acc[used], s=8 + 120 * count[used] / max(count.sum(), 1),
                       color=colour, label=f'{what}: ECE {ece:.3f}')
        ax.set(xlim=(0, 1), ylim=(0, 1.02), xlabel='confidence', title=f'{name} (n={right.size})')
        ax.set_aspect('equal')
        ax.legend(loc='upper left', fontsize=7, frameon=False)
    axes[0][0].set_ylabel('accuracy')
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path, dpi)
