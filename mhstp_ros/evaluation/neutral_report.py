"""The neutral-pose SVM under each label method, checked on test samples (thesis 6.2)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mhstp_ros.core.skeleton import Dataset
from mhstp_ros.evaluation.protocols import split_jobs
from mhstp_ros.evaluation.segmented import sample_context
from mhstp_ros.learn.neutral import (
    auto_labels,
    ground_truth_labels,
    motion_labels,
    neutral_profile,
    window_speeds,
)
from mhstp_ros.online.action_points import repetition_samples
from mhstp_ros.online.config import OnlineConfig
from mhstp_ros.online.recognizer import OnlineRecognizer

__all__ = ['NeutralReport', 'neutral_report']


@dataclass
class NeutralReport:
    """Neutral-pose SVM trained with one label method, checked on the test samples."""

    method: str
    cv_accuracy: float
    params: dict
    agreement: dict[str, float]            # reference label method -> % windows agreeing
    profiles: dict[str, np.ndarray]        # action -> (n_bins,) % neutral, time-normalised
    n_windows: int


def neutral_report(dataset: Dataset, protocol: str, config: OnlineConfig, *,
                   methods: Sequence[str] = ('auto', 'motion'), seed: int = 0,
                   mhstp_config=None, n_bins: int = 10) -> list[NeutralReport]:
    """Thesis 6.2: the SVM under each label method on the first split's test samples.

    Segment accuracy is the agreement of the SVM's test-window decisions with each label
    rule applied to the test samples (there is no manual neutral ground truth for KARD or
    UTD-MHAD; skeleton-csv streams add ``ground-truth`` from their intervals). Profiles are
    the % of windows called neutral at ``n_bins`` time-normalised points (Figures 45-48).
    """
    _, _, samples, jobs = split_jobs(dataset, protocol, 1, seed)[0]
    sp = jobs[0][0]
    train = [samples[i] for i in sp.train]
    # action points: their estimated repetitions, as the model trains on them
    test = repetition_samples([samples[i] for i in sp.test], config.points.lead_s,
                              config.points.tail_s)
    has_gt = all(s.start_s is not None or s.end_s is not None for s in samples)
    out = []
    for method in methods:
        cfg = dataclasses.replace(
            config, segmentation=dataclasses.replace(config.segmentation, labels=method),
            random_state=seed)
        rec = OnlineRecognizer(cfg, mhstp_config).fit(train)
        preds, refs = [], {m: [] for m in ('auto', 'motion') + (('ground-truth',)
                                                                  if has_gt else ())}
        per_label: dict[str, list[np.ndarray]] = {}
        for s in test:
            seq = sample_context(s)      # handles an interval open on one side
            wins, bounds, _ = rec.sample_windows(seq.times, seq.positions)
            if not wins:
                continue
            vecs = np.stack([rec.window_vector(w.raw) for w in wins])
            p = rec.neutral_windows(vecs)
            preds.append(p)
            per_label.setdefault(s.label, []).append(p)
            gt = None
            if s.start_s is not None or s.end_s is not None:
                gt = ground_truth_labels(
                    [w.t_start for w in wins], [w.t_end for w in wins],
                    [(-np.inf if s.start_s is None else s.start_s,
                      np.inf if s.end_s is None else s.end_s)])
            # auto as in training: edges, and what lies outside a stream sample's interval
            refs['auto'].append(auto_labels([len(wins)], [s.label],
                                            n_edge=rec.segmenter_.n_edge_, outside=[gt]))
            refs['motion'].append(motion_labels(
                [window_speeds(seq.times, seq.positions, bounds)], [s.label]))
            if has_gt:
                refs['ground-truth'].append(gt)
        allp = np.concatenate(preds)
        agreement = {m: 100.0 * float(np.mean(allp == np.concatenate(r)))
                     for m, r in refs.items()}
        profiles = {lab: 100.0 * neutral_profile(v, n_bins)
                    for lab, v in sorted(per_label.items())}
        profiles['(all actions)'] = 100.0 * neutral_profile(preds, n_bins)
        neutral = rec.segmenter_.neutral_
        out.append(NeutralReport(method, 100.0 * neutral.cv_accuracy_, neutral.best_params_,
                                 agreement, profiles, int(allp.size)))
    return out
