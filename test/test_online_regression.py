"""Real-data regression floors for the online recognizer on small KARD / UTD-MHAD slices.

The floors (``test/floors.py``) are deliberately below what the slices measure: they catch a
broken pipeline, not a 2 % drift. Slices: 5 actions, 6 subjects, alternating subjects
train/test, so each test trains on ~45 samples and decides ~45.
"""

from __future__ import annotations

import numpy as np
import pytest
from floors import check

from mhstp_ros.core.skeleton import Dataset
from mhstp_ros.evaluation.online import build_test_streams, run_stream
from mhstp_ros.online.config import GraphConfig, OnlineConfig
from mhstp_ros.online.recognizer import OnlineRecognizer
from mhstp_ros.online.streams import match_decisions

pytestmark = [pytest.mark.dataset, pytest.mark.slow]

SLICES = {
    'kard': ('KARD', ['bend', 'sit_down', 'stand_up', 'drink', 'high_arm_wave']),
    'utd-mhad': ('UTD-MHAD', ['wave', 'clap', 'sit_to_stand', 'stand_to_sit', 'squat']),
}


def _slice(datasets, key):
    from mhstp_ros.io.datasets import load_dataset

    folder, labels = SLICES[key]
    ds = load_dataset(f'{key}:{datasets / folder}')
    missing = set(labels) - set(ds.labels)
    assert not missing, f'{key}: labels {missing} not found; have {ds.labels}'
    subjects = sorted(ds.subjects, key=int)[:6]
    samples = [s for s in ds.samples if s.label in labels and s.subject in subjects]
    train = [s for s in samples if subjects.index(s.subject) % 2 == 0]
    test = [s for s in samples if subjects.index(s.subject) % 2 == 1]
    return ds, train, test


@pytest.fixture(scope='module', params=sorted(SLICES))
def trained(request, datasets):
    ds, train, test = _slice(datasets, request.param)
    cfg = OnlineConfig(mode='3b', graph=GraphConfig(n_poses=20))
    return request.param, ds, OnlineRecognizer(cfg).fit(train), test


def test_segmented_accuracy_floor(trained):
    key, _, rec, test = trained
    decisions = [rec.classify_sequence(s.skeleton.times, s.skeleton.positions) for s in test]
    acc = np.mean([d.label == s.label for d, s in zip(decisions, test, strict=True)])
    print(f'{key}: mode-3b segmented accuracy {acc:.3f}')
    check(f'online.{key}.segmented', acc)
    assert all(0.0 <= d.confidence <= 1.0 for d in decisions)
    assert {d.stage for d in decisions} <= {1, 2}


def test_calibrated_confidences_are_not_all_certain(trained):
    # the in-sample stage-1 temperature gives 1.00 to nearly every decision; the calibrated
    # maps are fitted on held-out inner-fold runs of the training subjects
    key, _, rec, test = trained
    state = rec.classifier_.confidence_
    assert state['report']['by'] == 'held_out_runs'
    decisions = [rec.classify_sequence(s.skeleton.times, s.skeleton.positions) for s in test]
    conf = np.array([d.confidence for d in decisions if d.label != 'unknown'])
    print(f'{key}: calibrated confidence min {conf.min():.3f} mean {conf.mean():.3f}; maps '
          f'{state["stage1"]["method"]} / {state["stage2"]["method"]}')
    assert conf.size and np.all((conf >= 0.0) & (conf <= 1.0))
    assert conf.min() < 0.999                                   # not every one certain


def test_stream_detection_floor(trained):
    key, ds, rec, test = trained
    sub = Dataset(ds.name, test, ds.recordings, ds.nominal_fps)
    streams = build_test_streams(sub, range(len(test)), gap_s=1.0, seed=0)
    hits = total = 0
    for stream in streams:
        decisions, cost, rejected = run_stream(rec, stream)
        matches, _, _ = match_decisions(decisions, stream.truth)
        hits += len(matches)
        total += len(stream.truth)
        assert rejected == 0
        # decisions are ordered in time and never before their run ends
        assert all(d.t_decided >= d.t_end for d in decisions)
    print(f'{key}: stream recall {hits / total:.3f} ({hits}/{total})')
    check(f'online.{key}.stream_recall', hits / total)


def test_model_file_round_trip_on_real_data(trained, tmp_path):
    _, _, rec, test = trained
    rec2 = OnlineRecognizer.load(rec.save(tmp_path / 'm.npz'))
    for s in test[:5]:
        a = rec.classify_sequence(s.skeleton.times, s.skeleton.positions)
        b = rec2.classify_sequence(s.skeleton.times, s.skeleton.positions)
        assert _same(a, b)


def _same(a, b) -> bool:
    """Decisions equal field by field, NaN equal to NaN (an undecidable stage-1 margin)."""
    from dataclasses import astuple
    return all(x == y or (isinstance(x, float) and np.isnan(x) and np.isnan(y))
               for x, y in zip(astuple(a), astuple(b), strict=True))


def test_cli_train_and_eval_online(datasets, tmp_path, capsys):
    import json

    from mhstp_ros.cli.main import main

    spec = f'kard:{datasets / "KARD"}'
    out = tmp_path / 'm.npz'
    assert main(['train', '--dataset', spec, '--out', str(out), '--subjects', '1', '2', '3',
                 '--labels-only', 'bend', 'sit_down', '--set', 'graph.n_poses=8']) == 0
    printed = capsys.readouterr()
    assert 'phases: features ' in printed.out and ', routing ' in printed.out
    assert printed.err == ''                     # not a terminal: no progress bars
    rec = OnlineRecognizer.load(out)
    assert rec.classes_ == ['bend', 'sit_down']
    js = tmp_path / 'r.json'
    png = tmp_path / 'reliability.png'
    assert main(['eval', 'online', '--dataset', spec, '--labels-only', 'bend', 'sit_down',
                 '--set', 'graph.n_poses=8', '--quiet', '--json', str(js),
                 '--reliability-png', str(png)]) == 0
    text = capsys.readouterr().out
    assert 'stage-1 miscls' in text and 'F1 vs latency tolerance' in text
    assert 'confidence calibration (held-out test samples' in text and 'ECE before' in text
    assert 'confidence calibration (stream decisions' in text
    assert png.read_bytes()[:4] == b'\x89PNG'
    doc = json.loads(js.read_text())
    seg, stream = doc['results']
    for key in ('accuracy_mean', 'accuracy_std', 'n_test', 'unknown_rate', 'stage2_rate'):
        assert key in seg
    assert seg['n_test'] == 30 and 0 <= seg['accuracy_mean'] <= 100
    published = seg['calibration']['published']
    assert published['n'] <= 30 and 0 <= published['ece_after'] <= 1
    for key in ('f1_mean', 'precision_mean', 'recall_mean', 'latency_p50_s', 'latency_p95_s'):
        assert key in stream
    assert stream['calibration']['published']['n'] <= stream['n_decisions']
    assert main(['eval', 'online', '--dataset', spec, '--labels-only', 'nope']) == 2


def test_cli_novelty_evaluation_on_real_data(datasets, tmp_path, capsys):
    import json

    from mhstp_ros.cli.main import main

    spec = f'kard:{datasets / "KARD"}'
    js = tmp_path / 'n.json'
    assert main(['eval', 'online', '--dataset', spec, '--labels-only', *SLICES['kard'][1],
                 '--novel-classes', '1', '--no-segmented', '--no-stream', '--quiet',
                 '--json', str(js)]) == 0
    assert 'novelty rejection (1 random actions left out' in capsys.readouterr().out
    (item,) = json.loads(js.read_text())['results']
    assert item['kind'] == 'novelty' and len(item['novel_labels'][0]) == 1
    assert item['n_novel_test'] > 0 and item['n_test'] > item['n_novel_test']
    # the held-out action must be told from the trained ones better than chance
    print(f'kard: novelty AUROC {item["auroc_mean"]:.3f}')
    check('online.kard.novelty_auroc', item['auroc_mean'])
    rates = item['by_quantile']
    assert [r['quantile'] for r in rates] == [0.01, 0.05, 0.1, 0.2]
    # a higher quantile rejects at least as much of both
    for key in ('novel_rejected_mean', 'known_rejected_mean'):
        values = [r[key] for r in rates]
        assert values == sorted(values) and 0 <= values[0] and values[-1] <= 100
