"""One offline evaluation split as a job: features, fits and predictions, serial or parallel.

:func:`run_split` fits every configuration of a feature group on one split's training
samples and predicts its test samples; :func:`run_jobs` runs a list of such jobs one by one
or in ``joblib`` worker processes and returns their results in job order, so a parallel
evaluation prints exactly what a serial one does.

Features that depend on the training samples are computed per split: the learned bone
lengths (size normalisation ``'learned'``, the default) shape every view, and the augmented
copies are featurised with them. When no grid learns its sizes (``size`` ``'thesis'`` or
``'none'``) the featurizer has nothing to learn, and :class:`FeatureCache` computes every
sample's rows (and its augmented copies') once for all splits. Reducers and classifiers
are always fitted per split.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from mhstp_ros.core.skeleton import Sample
from mhstp_ros.errors import ConfigError
from mhstp_ros.evaluation.splits import Split
from mhstp_ros.features.featurizer import MHSTPFeaturizer
from mhstp_ros.offline.config import OfflineConfig
from mhstp_ros.offline.recognizer import OfflineRecognizer

__all__ = ['SplitOutcome', 'FeatureCache', 'learns_from_training', 'run_split', 'run_jobs',
           'default_jobs', 'core_jobs', 'check_jobs']


@dataclass
class SplitOutcome:
    """Predictions of one configuration on one split.

    Attributes:
        pred: (n_test,) predicted labels.
        seconds_per_sample: featurising plus classifying one test sample, seconds.
        cpu_seconds: process CPU time of the whole split job (features and every model of
            its feature group), seconds; less sensitive to other work on the machine than
            wall time.
    """

    pred: np.ndarray
    seconds_per_sample: float
    cpu_seconds: float = float('nan')


def learns_from_training(featurizer: MHSTPFeaturizer) -> bool:
    """Whether ``featurizer``'s rows depend on the samples it is fitted on.

    Its only fitted state is the reference bone lengths, used by a grid whose
    normalisation has ``size='learned'`` (the trajectory, kinematics and frame views use
    the main grid's normalisation).
    """
    return bool(featurizer.learn_sizes) and any(
        g.normalization.size == 'learned' for g in featurizer.grids)


class FeatureCache:
    """Every sample's feature rows, computed once, for a featurizer that learns nothing.

    Args:
        featurizer: an unfitted featurizer for which :func:`learns_from_training` is false.
        samples: the samples splits index into.

    Rows are bit-identical to what a per-split featurizer computes (each row depends on its
    own sample only); :meth:`train` lays them out as
    :meth:`~mhstp_ros.features.featurizer.MHSTPFeaturizer.transform_train` does.
    """

    def __init__(self, featurizer: MHSTPFeaturizer, samples: Sequence[Sample]):
        if learns_from_training(featurizer):
            raise ConfigError('FeatureCache: these features depend on the training samples '
                              '(learned bone lengths); featurise per split instead')
        self.featurizer = featurizer.fit(list(samples[:1]))
        self.rows, source = self.featurizer.transform_train(list(samples))
        self.n = len(samples)
        # augmented rows of sample i: self.rows[self._extra[i]]
        extra = np.flatnonzero(np.arange(len(source)) >= self.n)
        self._extra = [extra[source[extra] == i] for i in range(self.n)]

    def test(self, idx: Sequence[int]) -> np.ndarray:
        """Rows of the samples ``idx`` (never augmented)."""
        return self.rows[np.asarray(idx, dtype=np.intp)]

    def train(self, idx: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """``(x, source)`` of the training samples ``idx``: originals, then their copies."""
        idx = np.asarray(idx, dtype=np.intp)
        parts = [idx] + [self._extra[i] for i in idx]
        src = [np.arange(len(idx))] + [np.full(len(self._extra[i]), k, dtype=np.intp)
                                       for k, i in enumerate(idx)]
        return self.rows[np.concatenate(parts)], np.concatenate(src)


def run_split(configs: Sequence[OfflineConfig], samples: Sequence[Sample], split: Split,
              cache: FeatureCache | None = None) -> list[SplitOutcome]:
    """Fit each of ``configs`` (one feature group) on ``split``'s training samples.

    The configurations share features (they differ only in reducer and classifier);
    ``cache`` supplies them when they do not depend on the training samples. Models are
    fitted without calibration (the predictions do not use the softmax temperatures).
    """
    c0 = time.process_time()
    y_all = np.array([s.label for s in samples])
    train = [samples[i] for i in split.train]
    test = [samples[i] for i in split.test]
    t0 = time.perf_counter()
    if cache is not None:
        feat = cache.featurizer
        x_te = cache.test(split.test)
        feat_s = (time.perf_counter() - t0) / max(len(test), 1)
        x_tr, source = cache.train(split.train)
    else:
        feat = OfflineRecognizer.from_config(configs[0]).make_featurizer().fit(train)
        x_te = feat.transform(test)
        feat_s = (time.perf_counter() - t0) / max(len(test), 1)
        x_tr, source = feat.transform_train(train)
    y_tr = y_all[np.asarray(split.train, dtype=np.intp)][source]
    out = []
    for cfg in configs:
        model = OfflineRecognizer.from_config(cfg)
        model.featurizer_ = feat
        model.fit_features(x_tr, y_tr, groups=source, calibrate=False)
        t1 = time.perf_counter()
        pred = model.predict_features(x_te)
        cls_s = (time.perf_counter() - t1) / max(len(test), 1)
        out.append(SplitOutcome(pred, feat_s + cls_s))
    cpu = time.process_time() - c0
    for o in out:
        o.cpu_seconds = cpu
    return out


def check_jobs(jobs: int | None) -> int | None:
    """``jobs`` unchanged if ``None`` (automatic) or an integer >= 1, else ConfigError."""
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ConfigError(f'jobs must be an integer >= 1 (or unset: automatic), got {jobs!r}')
    return jobs


def core_jobs(n_tasks: int) -> int:
    """Worker processes for ``n_tasks`` jobs: one per core this process may run on.

    At least 1, at most ``n_tasks``. The training's default: its folds give the same model
    in any number of processes, and the 1-minute load of :func:`default_jobs` still counts
    the previous training for a minute after it ended.
    """
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return int(max(1, min(n_tasks, cores)))


def default_jobs(n_tasks: int) -> int:
    """Worker processes for ``n_tasks`` jobs: the cores the 1-minute load leaves free.

    At least 1, at most ``n_tasks``; 1 where the load average is unknown.
    """
    cores = os.cpu_count() or 1
    try:
        busy = os.getloadavg()[0]
    except (AttributeError, OSError):
        return 1
    return int(max(1, min(n_tasks, cores - int(round(busy)))))


def run_jobs(fn: Callable, jobs: Sequence[tuple], n_jobs: int,
             on_done: Callable[[int], None] | None = None) -> list:
    """``[fn(*args) for args in jobs]``, in ``n_jobs`` worker processes when > 1.

    Results come back in job order whatever the order the workers finish in;
    ``on_done(i)`` is called as result ``i`` arrives (e.g. to move a progress bar).
    """
    results = []
    for i, res in enumerate(_results(fn, jobs, n_jobs)):
        results.append(res)
        if on_done is not None:
            on_done(i)
    return results


def _results(fn: Callable, jobs: Sequence[tuple], n_jobs: int) -> Iterator:
    if n_jobs <= 1 or len(jobs) <= 1:
        return (fn(*args) for args in jobs)
    from joblib import Parallel, delayed

    return Parallel(n_jobs=n_jobs, return_as='generator')(delayed(fn)(*args) for args in jobs)
