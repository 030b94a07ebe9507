"""The published confidence of each stage, calibrated on held-out runs of training subjects.

A decision's ``confidence`` should be right about as often as it says. Stage 1's softmax
temperature is fitted on the training runs themselves (:meth:`Stage1.fit
<mhstp_ros.online.stage1.Stage1.fit>`), where the graph has seen every run, and stage 2's on
scores of the training clips; both are over-confident on people the model never saw. The
routing calibration (:func:`mhstp_ros.online.calibration.calibrate_routing`) already decides
every training run with inner models fitted on the other subjects' folds; their scores
(:class:`~mhstp_ros.online.calibration.HeldOutRuns`) are reused here, so the calibration
costs no refit. Each stage gets a :class:`~mhstp_ros.learn.confidence.ConfidenceMap` fitted
on the runs that stage would publish under the chosen routing (stage 1: the runs it
decides; stage 2: the runs routed to it), or on every held-out run when those are fewer
than :data:`~mhstp_ros.learn.confidence.MIN_RUNS`.

A model without held-out runs (routing not calibrated, one training subject) keeps the
training-fit temperatures (map ``identity``); the report says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mhstp_ros.errors import ModelError
from mhstp_ros.learn.confidence import MIN_RUNS, ConfidenceMap, fit_confidence_map
from mhstp_ros.online.calibration import HeldOutRuns
from mhstp_ros.online.decision import UNKNOWN

__all__ = ['STAGES', 'RunConfidence', 'calibrate_confidence', 'confidence_maps',
           'describe_maps', 'uncalibrated']

#: The stages with a confidence map, by their key in the model metadata.
STAGES: tuple[str, ...] = ('stage1', 'stage2')


@dataclass
class RunConfidence:
    """Both stages' confidence in their own label for one decided run.

    ``*_before``: the stage's training-fit softmax; ``*_after``: its calibrated map (what is
    published). Stage 2's fields are empty (``''``, ``nan``) when it did not run; stage 1's
    ``nan`` when it found no label. ``stage`` and ``label``: what was published (``0`` and
    ``'unknown'`` when novelty rejected the run).
    """

    stage1_label: str
    stage1_before: float = math.nan
    stage1_after: float = math.nan
    stage2_label: str = ''
    stage2_before: float = math.nan
    stage2_after: float = math.nan
    stage: int = 0
    label: str = UNKNOWN


def uncalibrated(stage1_temperature: float, stage2_temperature: float, why: str) -> dict:
    """The ``confidence_`` state of a model without held-out runs: training-fit temperatures."""
    return {'stage1': ConfidenceMap('identity', float(stage1_temperature)).to_dict(),
            'stage2': ConfidenceMap('identity', float(stage2_temperature)).to_dict(),
            'report': {'by': 'none', 'note': why}}


def _subset(preferred: np.ndarray, usable: np.ndarray) -> tuple[np.ndarray, str]:
    rows = preferred & usable
    if rows.sum() >= MIN_RUNS:
        return rows, 'published'
    return usable, 'all'


def calibrate_confidence(held: HeldOutRuns, stage1_temperature: float,
                         stage2_temperature: float) -> dict:
    """The ``confidence_`` state (maps and report) fitted on the held-out runs ``held``.

    ``stage1_temperature`` / ``stage2_temperature``: the training-fit temperatures, kept
    by a stage with too few held-out runs.
    """
    col = {c: i for i, c in enumerate(held.classes)}
    y = np.array([col.get(str(lab), -1) for lab in held.labels], dtype=np.intp)
    out: dict = {'report': {'by': 'held_out_runs', 'runs': int(len(y))}}
    for stage, scores, preferred, fallback in (
            ('stage1', held.stage1_scores, held.stage1_decided, stage1_temperature),
            ('stage2', held.stage2_scores, ~held.stage1_decided, stage2_temperature)):
        usable = np.isfinite(scores).any(axis=1)
        rows, which = _subset(preferred, usable)
        cmap, report = fit_confidence_map(scores[rows], y[rows], held.folds[rows],
                                          fallback=fallback)
        out[stage] = cmap.to_dict()
        out['report'][stage] = {'fitted_on': which, **report}
    return out


def confidence_maps(state: object, where: str) -> dict[str, ConfidenceMap]:
    """The maps of a ``confidence_`` state (e.g. read from a model file), validated."""
    if not isinstance(state, dict):
        raise ModelError(f'{where}: confidence calibration must be a mapping, got {state!r}')
    missing = [s for s in STAGES if s not in state]
    if missing:
        raise ModelError(f'{where}: confidence calibration lacks {", ".join(missing)}')
    return {s: ConfidenceMap.from_dict(state[s], f'{where} ({s} confidence map)')
            for s in STAGES}


def describe_maps(state: dict) -> str:
    """One line naming each stage's map and its parameters (evaluation output)."""
    parts = []
    for stage in STAGES:
        m = state[stage]
        text = f'{stage} {m["method"]} T {m["temperature"]:.3g}'
        if m['method'] == 'platt':
            text += f' a {m["slope"]:.3g} b {m["offset"]:.3g}'
        rep = state.get('report', {}).get(stage)
        if isinstance(rep, dict) and 'runs' in rep:
            text += f' ({rep["runs"]} {rep.get("fitted_on", "")} held-out runs)'
        parts.append(text)
    return '; '.join(parts)
