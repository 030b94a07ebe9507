"""Offline evaluation protocols (thesis 5.2.1 Tests 1-3, cross-subject, LOSO) and sweeps.

Every figure is computed here from the real data each time (nothing is stored between runs):
per split the bone lengths, reducer and classifier are fitted on the training samples only,
the test samples are classified, and accuracies are averaged over repeats/subjects. Splits
run in parallel worker processes when cores are free (:mod:`mhstp_ros.evaluation.split_runs`).

Protocols (see ``docs/offline.md`` for where they differ from the thesis):

* ``thesis``: Test 1 = 1/3 of each action's samples train, Test 2 = 2/3, Test 3 = a random
  half of the subjects train; each repeated ``repeats`` times with seeds ``seed + r``. On
  MSR Action3D per subset AS1/AS2/AS3 and their mean, next to thesis Table 3 and the Li et
  al. / STOP figures the thesis quotes.
* ``cross-subject``: the literature's alternating split (MSR: 1 3 5 7 9 train; UTD 1 3 5 7),
  once; on MSR for all 20 actions and per subset.
* ``loso``: leave one subject out, mean and std over the held-out subjects.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from mhstp_ros import configuration
from mhstp_ros.core.skeleton import Dataset
from mhstp_ros.errors import ConfigError
from mhstp_ros.evaluation.plots import save_confusion_plots
from mhstp_ros.evaluation.protocols import PROTOCOLS, splits_for, subsets_for
from mhstp_ros.evaluation.split_runs import (
    FeatureCache,
    check_jobs,
    default_jobs,
    learns_from_training,
    run_jobs,
    run_split,
)
from mhstp_ros.offline.config import MODEL_SECTIONS, OfflineConfig, without_model_sections
from mhstp_ros.offline.recognizer import OfflineRecognizer

__all__ = ['PROTOCOLS', 'THESIS_TABLE3', 'LI_ET_AL', 'STOP', 'SKELETON_FFT', 'CellResult',
           'evaluate', 'format_table', 'results_json', 'save_confusion_plots', 'parse_sweep',
           'sweep_configs', 'format_sweep']

#: Thesis Table 3 (interpolated MH-STP, 10x10x10x3, OCL 40, delay 100), {(subset, test): %}.
THESIS_TABLE3 = {
    ('AS1', 'Test 1'): 90.95, ('AS2', 'Test 1'): 90.15, ('AS3', 'Test 1'): 96.42,
    ('Mean', 'Test 1'): 92.51,
    ('AS1', 'Test 2'): 94.70, ('AS2', 'Test 2'): 91.26, ('AS3', 'Test 2'): 98.27,
    ('Mean', 'Test 2'): 94.74,
    ('AS1', 'Test 3'): 72.66, ('AS2', 'Test 3'): 66.73, ('AS3', 'Test 3'): 90.47,
    ('Mean', 'Test 3'): 76.62,
}
#: Li et al. 2010 (bag of 3D points) as quoted in thesis Tables 2-3.
LI_ET_AL = {
    ('AS1', 'Test 1'): 89.50, ('AS2', 'Test 1'): 89.00, ('AS3', 'Test 1'): 96.30,
    ('Mean', 'Test 1'): 91.36,
    ('AS1', 'Test 2'): 93.30, ('AS2', 'Test 2'): 92.90, ('AS3', 'Test 2'): 96.30,
    ('Mean', 'Test 2'): 94.20,
    ('AS1', 'Test 3'): 72.9, ('AS2', 'Test 3'): 71.90, ('AS3', 'Test 3'): 79.20,
    ('Mean', 'Test 3'): 74.70,
}
#: STOP (Vieira et al. 2012) as quoted in thesis Tables 2-3.
STOP = {
    ('AS1', 'Test 1'): 98.23, ('AS2', 'Test 1'): 94.82, ('AS3', 'Test 1'): 97.35,
    ('Mean', 'Test 1'): 96.80,
    ('AS1', 'Test 2'): 99.12, ('AS2', 'Test 2'): 96.95, ('AS3', 'Test 2'): 98.67,
    ('Mean', 'Test 2'): 98.25,
    ('AS1', 'Test 3'): 84.7, ('AS2', 'Test 3'): 81.30, ('AS3', 'Test 3'): 88.40,
    ('Mean', 'Test 3'): 84.80,
}
#: Skeleton FFT baseline of the STOP authors ("Skt." column of thesis Tables 2-3).
SKELETON_FFT = {
    ('AS1', 'Test 1'): 68.00, ('AS2', 'Test 1'): 73.86, ('AS3', 'Test 1'): 78.67,
    ('Mean', 'Test 1'): 73.51,
    ('AS1', 'Test 2'): 72.97, ('AS2', 'Test 2'): 70.67, ('AS3', 'Test 2'): 83.78,
    ('Mean', 'Test 2'): 75.81,
    ('AS1', 'Test 3'): 40.28, ('AS2', 'Test 3'): 50.00, ('AS3', 'Test 3'): 73.91,
    ('Mean', 'Test 3'): 54.73,
}


@dataclass
class CellResult:
    """Accuracies of one (subset, test) over its splits.

    ``cpu_seconds`` is, per split, the CPU time of its job (featurising and fitting every
    configuration that shares its features).
    """

    subset: str
    test: str
    accuracies: list[float] = field(default_factory=list)
    n_test: list[int] = field(default_factory=list)
    n_train: list[int] = field(default_factory=list)
    split_names: list[str] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)
    confusion: np.ndarray | None = None
    seconds_per_sample: list[float] = field(default_factory=list)
    cpu_seconds: list[float] = field(default_factory=list)

    @property
    def mean(self) -> float:
        """Mean accuracy in percent."""
        return 100.0 * float(np.mean(self.accuracies)) if self.accuracies else float('nan')

    @property
    def std(self) -> float:
        """Standard deviation of the accuracy over splits, percent (0 for one split)."""
        return 100.0 * float(np.std(self.accuracies)) if self.accuracies else float('nan')


def evaluate(dataset: Dataset, protocol: str,
             configs: Sequence[OfflineConfig] = (OfflineConfig(),), *, repeats: int = 10,
             seed: int = 0, subsets: Sequence[str] | None = None,
             tests: Sequence[str] | None = None, progress: bool = False,
             split_by: str = 'class', on_split: Callable[[str], None] | None = None,
             jobs: int | None = None, cache: bool = True) -> list[list[CellResult]]:
    """Run ``protocol`` for every configuration of ``configs`` on shared splits.

    Per split, features are computed once for all configurations that differ only in
    their reducer and classifier (:data:`~mhstp_ros.offline.config.MODEL_SECTIONS`; bone
    lengths learned on that split's training samples) and every such configuration is
    fitted on them, which is what makes sweeps affordable. Test samples are never
    augmented. ``split_by`` is the thesis Tests 1-2 split (:func:`splits_for`).

    ``jobs`` worker processes run the splits (``None``: the free cores,
    :func:`~mhstp_ros.evaluation.split_runs.default_jobs`); the results are the same as a
    serial run's. With ``cache``, features that do not depend on the training samples
    (no learned bone lengths) are computed once per subset instead of once per split
    (:class:`~mhstp_ros.evaluation.split_runs.FeatureCache`).

    Returns:
        One list per configuration, in order, of :class:`CellResult` per (subset, test);
        MSR thesis / cross-subject results include a ``'Mean'`` subset (mean over AS1-AS3
        of the subset means, as in the thesis tables).
    """
    configs = [cfg.validate() for cfg in configs]
    if not configs:
        raise ConfigError('no configuration to evaluate')
    if repeats < 1:
        raise ConfigError(f'repeats must be >= 1, got {repeats}')
    check_jobs(jobs)
    groups: dict[str, list[int]] = {}
    for i, cfg in enumerate(configs):
        key = repr(configuration.to_dict(without_model_sections(cfg)))
        groups.setdefault(key, []).append(i)
    plan = []
    for subset, idx in subsets_for(dataset, protocol):
        if subsets and subset not in subsets:
            continue
        samples = [dataset.samples[i] for i in idx]
        for test, split_list in splits_for(samples, protocol, repeats, seed, split_by):
            if tests and test not in tests:
                continue
            if not split_list:
                raise ConfigError(f'protocol {protocol} produced no split for {subset} {test}')
            plan.append((subset, test, samples, split_list))
    if not plan:
        raise ConfigError('nothing to evaluate (check --subsets/--tests)')
    caches: dict[tuple[str, int], FeatureCache] = {}
    work, where = [], []
    for pi, (subset, _test, samples, split_list) in enumerate(plan):
        for gi, members in enumerate(groups.values()):
            group_cfgs = [configs[ci] for ci in members]
            feat = OfflineRecognizer.from_config(group_cfgs[0]).make_featurizer()
            cached = None
            if cache and not learns_from_training(feat):
                if (subset, gi) not in caches:
                    caches[(subset, gi)] = FeatureCache(feat, samples)
                cached = caches[(subset, gi)]
            for si, split in enumerate(split_list):
                work.append((group_cfgs, samples, split, cached))
                where.append((pi, gi, si))
    n_jobs = default_jobs(len(work)) if jobs is None else min(jobs, len(work))
    bar = None
    if progress:
        tqdm.write(f'{len(work)} split fits on {n_jobs} worker process'
                   f'{"es" if n_jobs > 1 else ""}'
                   + (f'; features computed once per subset ({len(caches)} cache'
                      f'{"s" if len(caches) > 1 else ""})' if caches else ''))
        bar = tqdm(total=len(work), desc=f'eval {protocol}', unit='split', leave=False)

    def done(i: int) -> None:
        if bar is not None:
            bar.update(1)
        if on_split is not None:
            pi, _, si = where[i]
            subset, test, _, split_list = plan[pi]
            on_split(f'{subset} {test} {split_list[si].name}')

    try:
        outcomes = run_jobs(run_split, work, n_jobs, done)
    finally:
        if bar is not None:
            bar.close()
    by_key = dict(zip(where, outcomes, strict=True))
    out: list[list[CellResult]] = [[] for _ in configs]
    for pi, (subset, test, samples, split_list) in enumerate(plan):
        labels = sorted({s.label for s in samples})
        lab_idx = {lab: i for i, lab in enumerate(labels)}
        y_all = np.array([s.label for s in samples])
        cells = [CellResult(subset, test, labels=labels,
                            confusion=np.zeros((len(labels),) * 2, dtype=np.int64))
                 for _ in configs]
        for gi, members in enumerate(groups.values()):
            for si, split in enumerate(split_list):
                y_te = y_all[split.test]
                for ci, res in zip(members, by_key[(pi, gi, si)], strict=True):
                    cell = cells[ci]
                    cell.accuracies.append(float(np.mean(res.pred == y_te)))
                    cell.n_test.append(int(len(y_te)))
                    cell.n_train.append(int(len(split.train)))
                    cell.split_names.append(split.name)
                    cell.seconds_per_sample.append(res.seconds_per_sample)
                    cell.cpu_seconds.append(res.cpu_seconds)
                    np.add.at(cell.confusion,
                              (np.array([lab_idx[v] for v in y_te]),
                               np.array([lab_idx[v] for v in res.pred])), 1)
        for ci, cell in enumerate(cells):
            out[ci].append(cell)
    for cells_list in out:
        cells_list.extend(_mean_rows(cells_list))
    return out


def _mean_rows(cells: Sequence[CellResult]) -> list[CellResult]:
    """Thesis-style ``Mean`` rows over the MSR subsets AS1-AS3, one per test."""
    by_test: dict[str, list[CellResult]] = {}
    for c in cells:
        if c.subset in ('AS1', 'AS2', 'AS3'):
            by_test.setdefault(c.test, []).append(c)
    rows = []
    for test, group in by_test.items():
        if len(group) == 3:
            m = CellResult('Mean', test)
            m.accuracies = [float(np.mean([g.mean / 100.0 for g in group]))]
            # std of the mean: per-repeat means when the splits line up.
            if len({len(g.accuracies) for g in group}) == 1:
                per = np.mean([g.accuracies for g in group], axis=0)
                m.accuracies = [float(v) for v in per]
            m.n_test = [int(sum(np.mean(g.n_test) for g in group))]
            m.n_train = [int(sum(np.mean(g.n_train) for g in group))]
            rows.append(m)
    return rows


def format_table(cells: Sequence[CellResult], protocol: str) -> str:
    """A text table shaped like thesis Tables 2-3 (thesis protocol) or a simple list."""
    lines = []
    if protocol == 'thesis' and any(c.subset in ('AS1', 'AS2', 'AS3') for c in cells):
        tests = [t for t in ('Test 1', 'Test 2', 'Test 3') if any(c.test == t for c in cells)]
        head = f'{"":6}' + ''.join(
            f'| {t:^47}' for t in tests)
        sub = f'{"":6}' + ''.join(
            f'| {"Li":>6} {"Skt.":>6} {"STOP":>6} {"Thesis":>7} {"Ours (mean+-std)":>17} '
            for _ in tests)
        lines += [head, sub]
        for subset in ('AS1', 'AS2', 'AS3', 'Mean'):
            row = f'{subset:6}'
            for t in tests:
                c = next((c for c in cells if c.subset == subset and c.test == t), None)
                ours = f'{c.mean:6.2f} +- {c.std:5.2f}' if c else '-'
                key = (subset, t)
                row += (f'| {LI_ET_AL[key]:6.2f} {SKELETON_FFT[key]:6.2f} {STOP[key]:6.2f} '
                        f'{THESIS_TABLE3[key]:7.2f} {ours:>17} ')
            lines.append(row)
        n_sp = {c.test: len(c.accuracies) for c in cells if c.subset != 'Mean'}
        lines.append('splits per cell: ' + ', '.join(f'{t}: {n}' for t, n in n_sp.items()))
        return '\n'.join(lines)
    lines.append(f'{"subset":8} {"test":14} {"accuracy %":>18} {"splits":>6} {"n_test":>7} '
                 f'{"anchors":>0}')
    for c in cells:
        anchor = ''
        if protocol == 'cross-subject' and c.subset in ('AS1', 'AS2', 'AS3', 'Mean'):
            key = (c.subset, 'Test 3')
            anchor = (f'  Li {LI_ET_AL[key]:.1f}  STOP {STOP[key]:.1f}  '
                      f'thesis {THESIS_TABLE3[key]:.1f}')
        lines.append(f'{c.subset:8} {c.test:14} {c.mean:8.2f} +- {c.std:6.2f} '
                     f'{len(c.accuracies):6d} {int(np.sum(c.n_test)):7d}{anchor}')
    return '\n'.join(lines)


def results_json(cells: Sequence[CellResult], protocol: str, params: dict,
                 samples_note: dict | None = None) -> dict:
    """The JSON document written by ``--json``."""
    res = []
    for c in cells:
        item = {
            'subset': c.subset, 'test': c.test, 'accuracy_mean': round(c.mean, 4),
            'accuracy_std': round(c.std, 4), 'n_test': int(np.sum(c.n_test)),
            'n_test_per_split': [int(v) for v in c.n_test],
            'n_train_per_split': [int(v) for v in c.n_train],
            'n_splits': len(c.accuracies),
            'accuracies': [round(100.0 * a, 4) for a in c.accuracies],
        }
        key = (c.subset, c.test if protocol == 'thesis' else 'Test 3')
        if key in THESIS_TABLE3 and protocol in ('thesis', 'cross-subject'):
            item['reference'] = {'thesis_table3': THESIS_TABLE3[key], 'li_et_al': LI_ET_AL[key],
                                 'stop': STOP[key]}
        if c.seconds_per_sample:
            item['seconds_per_test_sample'] = float(np.median(c.seconds_per_sample))
        res.append(item)
    doc = {'protocol': protocol, 'results': res, 'params': params}
    if samples_note:
        doc['samples'] = samples_note
    return doc


# ---------------------------------------------------------------------------- sweeps

def parse_sweep(items: Sequence[str]) -> dict[str, list]:
    """``['grid.cells=10,20', 'reduction.n_components=[20, 40]']`` -> ``{key: values}``.

    Keys are dotted configuration keys (``--show-config`` lists them); values are a YAML
    list or comma-separated YAML scalars.
    """
    out: dict[str, list] = {}
    for item in items:
        key, sep, text = item.partition('=')
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f'sweep item {item!r} is not KEY=V1,V2,...')
        values = configuration.parse_values(text)
        if not values:
            raise ConfigError(f'sweep {key} has no values')
        out[key] = values
    return out


def sweep_configs(base: OfflineConfig, sweep: dict[str, list]
                  ) -> list[tuple[OfflineConfig, str, str]]:
    """``(config, row label, column label)`` for the cartesian product of ``sweep``.

    Rows are the combinations of the keys that change the features, columns those of the
    reducer and classifier keys (:data:`~mhstp_ros.offline.config.MODEL_SECTIONS`, named
    without their section), so a table shows the models fitted on the same features side
    by side.
    """
    keys = list(sweep)
    model = [k.split('.')[0] in MODEL_SECTIONS for k in keys]
    out = []
    for combo in itertools.product(*(sweep[k] for k in keys)):
        items = [f'{k}={configuration.yaml_scalar(v)}' for k, v in zip(keys, combo, strict=True)]
        cfg = configuration.apply_overrides(base, items, option='--sweep').validate()
        row = ' '.join(i for i, m in zip(items, model, strict=True) if not m) or 'base'
        col = ' '.join(i.split('.', 1)[1] for i, m in zip(items, model, strict=True)
                       if m) or 'base'
        out.append((cfg, row, col))
    return out


def format_sweep(results: Sequence[Sequence[CellResult]],
                 labels: Sequence[tuple[str, str]]) -> str:
    """Thesis Figure 44-style tables: rows = feature settings, columns = models, per test.

    ``labels`` is ``(row, column)`` per result (from :func:`sweep_configs`). Each cell
    shows the mean accuracy (over subsets' means where present); a second table gives the
    thesis' combined score: accuracy and speed (seconds per test sample) each min-max
    normalised over the sweep and weighted equally.
    """
    rows = list(dict.fromkeys(r for r, _ in labels))
    cols = list(dict.fromkeys(c for _, c in labels))
    tests = list(dict.fromkeys(c.test for cells in results for c in cells))
    width = max(10, *(len(n) for n in cols)) + 1
    row_w = max(len(r) for r in rows) + 1
    acc = np.full((len(tests), len(rows), len(cols)), np.nan)
    spd = np.full_like(acc, np.nan)
    for cells, (r, c) in zip(results, labels, strict=True):
        ri, ci = rows.index(r), cols.index(c)
        for ti, t in enumerate(tests):
            group = [x for x in cells if x.test == t]
            use = [x for x in group if x.subset == 'Mean'] or group
            acc[ti, ri, ci] = float(np.mean([x.mean for x in use]))
            sp = [s for x in group for s in x.seconds_per_sample]
            spd[ti, ri, ci] = float(np.median(sp)) if sp else np.nan
    lines = []
    header = f'{"features":{row_w}}' + ''.join(f'{n:>{width}}' for n in cols)
    for ti, t in enumerate(tests):
        lines += [f'accuracy % ({t})', header]
        lines += [f'{r:{row_w}}' + ''.join(f'{acc[ti, ri, ci]:>{width}.2f}'
                                           for ci in range(len(cols)))
                  for ri, r in enumerate(rows)]
        a, s = acc[ti], spd[ti]
        if a.size > 1 and np.nanmax(a) > np.nanmin(a):
            an = (a - np.nanmin(a)) / (np.nanmax(a) - np.nanmin(a))
            sn = (np.nanmax(s) - s) / (np.nanmax(s) - np.nanmin(s)) \
                if np.nanmax(s) > np.nanmin(s) else np.ones_like(s)
            score = 100 * (an + sn) / 2
            lines += [f'combined score (accuracy and speed normalised, equal weight) ({t})',
                      header]
            lines += [f'{r:{row_w}}' + ''.join(f'{score[ri, ci]:>{width - 1}.0f}%'
                                               for ci in range(len(cols)))
                      for ri, r in enumerate(rows)]
        lines.append('')
    return '\n'.join(lines)
