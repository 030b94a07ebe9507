"""The training-phase display of the command line, and the memoised calibration on real data."""

from __future__ import annotations

import io

import pytest

from mhstp_ros.cli.training_progress import training_progress
from mhstp_ros.online.calibration import calibrate_segmentation, segmentation_steps
from mhstp_ros.online.config import GraphConfig, OnlineConfig, SegmentationConfig
from mhstp_ros.online.progress import PHASES, PhaseTimer
from mhstp_ros.online.recognizer import OnlineRecognizer
from mhstp_ros.online.training import training_clips, training_sequences


def _drive(callback) -> dict[str, float]:
    timer = PhaseTimer(callback)
    for name in PHASES:
        if name == 'calibration':
            timer.skip(name)
            continue
        with timer.phase(name, 3) as step:
            for _ in range(3):
                step()
    return timer.seconds


def test_lines_per_phase_without_a_terminal():
    lines: list[str] = []
    stream = io.StringIO()                       # not a terminal: no bars
    progress = training_progress(say=lines.append, stream=stream, prefix='fold 1: ')
    seconds = _drive(progress)
    assert [line.split(':')[1].strip() for line in lines] == list(PHASES)
    assert lines[PHASES.index('calibration')] == 'fold 1: calibration: skipped'
    assert all(line.endswith(' s') for i, line in enumerate(lines)
               if PHASES[i] != 'calibration')
    assert list(seconds) == list(PHASES) and stream.getvalue() == ''


def test_bars_on_request_and_nothing_when_quiet():
    stream = io.StringIO()
    _drive(training_progress(stream=stream, bars=True))
    out = stream.getvalue()
    assert all(name in out for name in PHASES if name != 'calibration')
    assert training_progress(quiet=True, say=print) is None
    assert training_progress(stream=io.StringIO()) is None      # no terminal, no lines


def _kard_clips(datasets):
    """3 KARD subjects, 3 actions: a recognizer with its window stage fitted, its clips."""
    from mhstp_ros.io.datasets import load_dataset

    ds = load_dataset(f'kard:{datasets / "KARD"}')
    labels = ('bend', 'sit_down', 'high_arm_wave')
    subjects = sorted(ds.subjects, key=int)[:3]
    samples = [s for s in ds.samples if s.label in labels and s.subject in subjects]
    cfg = OnlineConfig(graph=GraphConfig(n_poses=10),
                       segmentation=SegmentationConfig(n_edge_candidates=(3, 1),
                                                       min_run_candidates=(2, 4)))
    rec = OnlineRecognizer(cfg)
    rec._new_stages()
    seqs = training_sequences(samples)
    rec.windows_.fit([q.positions for q, _ in seqs])
    clips, _ = training_clips(rec.windows_, samples, seqs)
    return rec, clips


@pytest.mark.dataset
@pytest.mark.slow
def test_memoised_calibration_chooses_as_a_fresh_one_on_real_kard(datasets):
    """3 KARD subjects, 3 actions: the memo and shared features change no figure."""
    rec, clips = _kard_clips(datasets)
    fresh = calibrate_segmentation(rec, clips, {}, memoise=False)
    steps: list[int] = []
    memo = calibrate_segmentation(rec, clips, {}, step=lambda: steps.append(1))
    assert fresh[1]['by'] == 'subject' and len(fresh[1]['stream_f1']) == 2 * 2 * 2
    assert memo == fresh
    # per fold: its streams, one refit per edge, its streams without rest and the replays
    # of each split level (3 levels and no split)
    assert len(rec.segmenter_.split_candidates()) == 4
    assert len(steps) == segmentation_steps(rec, clips) == 3 * (1 + 2 + 1 + 4)


@pytest.mark.dataset
@pytest.mark.slow
def test_split_calibration_pairs_each_inner_model_with_its_own_fold(datasets, monkeypatch):
    """A fold whose refit fails leaves a hole: the other folds keep their own streams."""
    from mhstp_ros.errors import ConfigError
    from mhstp_ros.online.segmentation_folds import FoldCalibration

    rec, clips = _kard_clips(datasets)
    real_fit, real_split = OnlineRecognizer.fit_stages, FoldCalibration.split
    edges_seen: list[int] = []
    paired: list[bool] = []

    def fit_failing_on_fold_0(self, train, edge, cache):
        first = edge not in edges_seen
        edges_seen.append(edge)
        if first:                                  # fold 0 of every n_edge candidate
            raise ConfigError('every window of the fold labelled neutral (forced)')
        return real_fit(self, train, edge, cache)

    def spy(self, rules, levels, which, *, step=None):
        paired.append(rules[0] in self.models)       # this fold's own refit of n_edge
        return real_split(self, rules, levels, which, step=step)

    monkeypatch.setattr(OnlineRecognizer, 'fit_stages', fit_failing_on_fold_0)
    monkeypatch.setattr(FoldCalibration, 'split', spy)
    (_, _, _, _), report = calibrate_segmentation(rec, clips, {})
    assert report['by'] == 'subject' and 'split' in report
    # one call per fold and level, the folds in turn for each level
    assert paired == [False, True, True] * len(rec.segmenter_.split_candidates())


@pytest.mark.dataset
@pytest.mark.slow
def test_parallel_calibration_chooses_as_the_serial_one_on_real_kard(datasets):
    """Folds in forked workers: the same counts, report and rules as one after the other."""
    from mhstp_ros.online.fold_pool import can_fork

    if not can_fork():
        pytest.skip('no fork start method on this platform')
    rec, clips = _kard_clips(datasets)
    serial = calibrate_segmentation(rec, clips, {})
    steps: list[int] = []
    parallel = calibrate_segmentation(rec, clips, {}, jobs=2,
                                      step=lambda: steps.append(1))
    assert serial[1]['by'] == 'subject' and 'split' in serial[1]
    assert parallel == serial
    assert len(steps) == segmentation_steps(rec, clips)


@pytest.mark.dataset
def test_run_rows_filled_before_any_fit_equal_a_fitted_stage2s(datasets):
    """The calibration fills the training runs' stage-2 rows before fitting: same rows."""
    import numpy as np

    from mhstp_ros.online.training import cached_vector, training_runs

    rec, clips = _kard_clips(datasets)
    clips = clips[:12]
    s2 = rec.classifier_.stage2
    grid, bones = rec.windows_.mhstp_config_, rec.windows_.bone_lengths_
    vecs = np.stack([cached_vector(rec.windows_, w, {}) for c in clips for w in c.windows])
    runs = training_runs(clips, vecs, rec.segmenter_.training_labels(clips, 3), ())
    spans = [(ix[0], ix[-1], lo, hi) for ix, (lo, hi) in zip(runs.index, runs.spans,
                                                            strict=True)]
    filled: dict = {}
    s2.fill_run_rows(runs.windows, spans, filled, grid, bones)
    fitted = s2.fit([c.sample for c in clips], {}, grid, bones)
    assert len(spans) > 5 and len([k for k in filled if k[0] == 's2run']) == len(spans)
    for span in spans:
        row = fitted.run_rows(runs.windows, *span, {})
        assert np.array_equal(s2.run_rows(runs.windows, *span, filled), row)


@pytest.mark.dataset
@pytest.mark.slow
def test_training_with_two_jobs_writes_the_one_job_model_on_real_kard(datasets, tmp_path,
                                                                      monkeypatch):
    """jobs=2 (fold workers, the final neutral SVM beside the prefill, stage 2 in a thread
    beside the graph): every array of the model file as with jobs=1."""
    import threading

    import numpy as np

    from mhstp_ros.online.fold_pool import can_fork
    from mhstp_ros.online.segmentation import Segmenter

    if not can_fork():
        pytest.skip('no fork start method on this platform')
    _, clips = _kard_clips(datasets)
    samples = [clip.sample for clip in clips]
    cfg = OnlineConfig(graph=GraphConfig(n_poses=10),
                       segmentation=SegmentationConfig(n_edge_candidates=(3, 1),
                                                       min_run_candidates=(2, 4)))
    seen: list[str] = []
    threads: list[str] = []
    real = Segmenter.new_neutral

    def spy(self, vecs, neutral):
        threads.append(threading.current_thread().name)
        return real(self, vecs, neutral)

    monkeypatch.setattr(Segmenter, 'new_neutral', spy)
    files = []
    for jobs in (1, 2):
        threads.clear()
        rec = OnlineRecognizer(cfg).fit(samples, jobs=jobs,
                                        progress=lambda name, *_: seen.append(name))
        files.append(np.load(rec.save(tmp_path / f'jobs{jobs}.npz')))
    # with two jobs the final neutral SVM (n_edge 3, the first candidate and the chosen
    # one) came from the thread beside the prefill, not from the final fit
    assert rec.segmenter_.n_edge_ == 3 and threads == ['mhstp-neutral']
    one, two = files
    assert sorted(one.files) == sorted(two.files) and len(one.files) > 30
    differ = [k for k in one.files if k != '__meta__'
              and not np.array_equal(one[k], two[k], equal_nan=one[k].dtype.kind in 'fc')]
    assert differ == []
    # both runs reported every phase, in the order of PHASES
    order = list(dict.fromkeys(seen))
    assert order == [p for p in PHASES if p in order] and 'stage 2' in order
