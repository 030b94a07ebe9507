"""Two-stage online recognizer and live sessions on a labelled SYNTHETIC two-action stream.

The synthetic body stands still (neutral), then raises its right or left arm sideways and
lowers it again; every sample starts and ends with 15 still frames (3 windows), like the
rest-to-rest clips of KARD and UTD-MHAD.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from _mhstp_synth import REST

from mhstp_ros.configuration import from_dict
from mhstp_ros.core.skeleton import JOINT_INDEX, Sample, SkeletonSequence
from mhstp_ros.errors import ConfigError, DataError, ModelError
from mhstp_ros.learn.action_graph import GraphResult
from mhstp_ros.online.config import NoveltyConfig, OnlineConfig
from mhstp_ros.online.decision import Decision
from mhstp_ros.online.progress import PHASES
from mhstp_ros.online.recognizer import OnlineRecognizer

FPS = 30.0


def _rest(n, rng):
    pos = np.repeat(REST[None], n, axis=0) + rng.normal(scale=0.002, size=(n, 20, 3))
    return pos


def _raise(side, n, rng):
    """One arm raised sideways to the horizontal and lowered (body frame)."""
    pos = _rest(n, rng)
    sign = -1.0 if side == 'right' else 1.0
    ang = (math.pi / 2) * np.sin(np.linspace(0, math.pi, n))
    sh = REST[JOINT_INDEX[f'shoulder_{side}']]
    for name, r in (('elbow', 0.27), ('wrist', 0.52), ('hand', 0.6)):
        j = JOINT_INDEX[f'{name}_{side}']
        pos[:, j, 0] = sh[0]
        pos[:, j, 1] = sh[1] + sign * r * np.sin(ang)
        pos[:, j, 2] = sh[2] - r * np.cos(ang)
    return pos


def _to_sensor(pos):
    out = pos.copy()
    out[..., :2] *= -1.0
    return out + np.array([2.5, 0.1, 1.0])


LABELS = {'right': 'raise_right', 'left': 'raise_left'}


def _sample(side, i, rng, rest=15):
    n_act = int(rng.integers(26, 36))
    pos = np.concatenate([_rest(rest, rng), _raise(side, n_act, rng), _rest(rest, rng)])
    seq = SkeletonSequence(np.arange(len(pos)) / FPS, _to_sensor(pos))
    return Sample(f'{side}{i}', LABELS[side], seq, subject=str(i % 4 + 1))


#: Sizes for the small synthetic training set (20 clips of about 12 windows).
SMALL = {'graph': {'n_poses': 6, 'dim': 5}, 'stage2': {'reduction': {'n_components': 5}},
         'segmentation': {'neutral_dim': 10, 'n_edge': 3, 'neutral_max_samples': 600}}


def _config(mode='3b', **sections):
    """The default config with :data:`SMALL` sizes; ``sections`` update a section by name.

    Values are nested mappings of keys as :meth:`OnlineConfig.to_dict` writes them, e.g.
    ``stage2={'classifier': {'kind': 'svm'}}``; a nested section keeps its other keys.
    """
    cfg = OnlineConfig(mode=mode)
    for values in (SMALL, sections):
        cfg = from_dict(OnlineConfig, values, base=cfg)
    return cfg


@pytest.fixture(scope='module')
def samples():
    rng = np.random.default_rng(0)
    return [_sample(side, i, rng) for side in ('right', 'left') for i in range(10)]


@pytest.fixture(scope='module')
def recognizer(samples):
    return OnlineRecognizer(_config()).fit(samples)


def _stream(rng, order=('right', 'left', 'right')):
    """Rest / action / rest ... at 30 fps; returns positions, times, true (label, start, end)."""
    parts, truth, n = [_rest(30, rng)], [], 30
    for side in order:
        act = _raise(side, 30, rng)
        truth.append((LABELS[side], n / FPS, (n + len(act) - 1) / FPS))
        parts += [act, _rest(30, rng)]
        n += len(act) + 30
    pos = _to_sensor(np.concatenate(parts))
    return pos, np.arange(len(pos)) / FPS, truth


def _run(session, pos, times, body=0):
    out = []
    for t, p in zip(times, pos, strict=True):
        out += session.push(body, t, p)
    return out + session.flush(times[-1])


def test_segmented_samples_are_classified(recognizer):
    rng = np.random.default_rng(5)
    test = [_sample(side, i, rng) for side in ('right', 'left') for i in range(4)]
    for s in test:
        d = recognizer.classify_sequence(s.skeleton.times, s.skeleton.positions)
        assert isinstance(d, Decision) and d.label == s.label
        assert 0.0 <= d.confidence <= 1.0 and d.stage in (1, 2)
    assert recognizer.classes_ == ['raise_left', 'raise_right']


def test_two_action_stream_is_segmented_at_the_right_boundaries(recognizer):
    pos, times, truth = _stream(np.random.default_rng(1))
    decisions = _run(recognizer.new_session(), pos, times)
    assert [d.label for d in decisions] == [lab for lab, _, _ in truth]
    win = 5 / FPS
    for d, (_, start, end) in zip(decisions, truth, strict=True):
        # the run covers the movement to within two windows at each end
        assert abs(d.t_start - start) <= 2 * win + 1e-9
        assert abs(d.t_end - end) <= 2 * win + 1e-9
        # decided at most one window plus the neutral confirmation after the true end
        assert 0 <= d.t_decided - end <= 3 * win + 1e-9
        assert d.reason.startswith('neutral') and d.n_windows >= 2
        assert np.isfinite(d.margin) or d.margin == math.inf


def test_bodies_are_recognised_independently(recognizer):
    rng = np.random.default_rng(2)
    pos_a, times, truth_a = _stream(rng, ('right', 'left'))
    pos_b, _, truth_b = _stream(rng, ('left', 'right'))
    session = recognizer.new_session()
    out = []
    for i, t in enumerate(times):   # interleaved frames of two bodies at the same stamps
        out += session.push(7, t, pos_a[i])
        out += session.push(9, t, pos_b[i])
    out += session.flush(times[-1])
    assert [d.label for d in out if d.body == 7] == [lab for lab, _, _ in truth_a]
    assert [d.label for d in out if d.body == 9] == [lab for lab, _, _ in truth_b]


def test_malformed_frames_do_not_change_the_decisions(recognizer):
    pos, times, _ = _stream(np.random.default_rng(3), ('left',))
    clean = _run(recognizer.new_session(), pos, times)
    session = recognizer.new_session()
    out = []
    for i, (t, p) in enumerate(zip(times, pos, strict=True)):
        if i == 50:
            for bad_t, bad in ((t, np.full((20, 3), np.nan)), (t, p[:15]),
                               (times[i - 3], p)):
                with pytest.raises(DataError):
                    session.push(0, bad_t, bad)
        out += session.push(0, t, p)
    out += session.flush(times[-1])
    assert session.rejected == {'no_joints': 1, 'bad_shape': 1, 'time_backwards': 1}
    assert [(d.label, d.t_start, d.t_end) for d in out] == \
        [(d.label, d.t_start, d.t_end) for d in clean]


def test_forget_and_flush_decide_the_pending_run(recognizer):
    pos, times, truth = _stream(np.random.default_rng(4), ('right',))
    cut = int(truth[0][2] * FPS) - 3       # stop just before the action ends
    session = recognizer.new_session()
    for t, p in zip(times[:cut], pos[:cut], strict=True):
        assert session.push(0, t, p) == []
    out = session.forget(0)
    assert len(out) == 1 and out[0].reason.startswith('forget') and session.bodies == []
    assert out[0].label == 'raise_right'
    assert session.forget(0) == []
    session2 = recognizer.new_session()
    for t, p in zip(times[:cut], pos[:cut], strict=True):
        session2.push(0, t, p)
    out2 = session2.flush(times[cut])
    assert len(out2) == 1 and out2[0].reason.startswith('flush')


def test_tracking_gap_decides_and_resets(recognizer):
    pos, times, truth = _stream(np.random.default_rng(6), ('left',))
    cut = int(truth[0][2] * FPS) - 3
    session = recognizer.new_session()
    for t, p in zip(times[:cut], pos[:cut], strict=True):
        session.push(0, t, p)
    out = session.push(0, times[cut] + 10.0, pos[0])
    assert len(out) == 1 and out[0].reason.startswith('gap')
    assert out[0].t_decided == pytest.approx(times[cut - 1])


def _fake_stage1(label, margin, scores=(0.0, -1.0)):
    def classify_run(z, decoder=None):
        return GraphResult(label, np.array(scores, dtype=float), margin, np.zeros(len(z), int))
    return classify_run


@pytest.mark.parametrize('mode,stage1,margin,expect_stage,expect_reason', [
    ('1', None, float('nan'), 1, ''),
    ('2', None, float('nan'), 1, ''),
    ('3a', None, float('nan'), 2, '+unknown'),
    ('3a', 'raise_left', 1.0, 1, ''),
    ('3b', 'raise_left', 1.0, 2, '+low_confidence'),
    ('3b', 'raise_left', 10.0, 1, ''),
])
def test_modes_route_to_stage_two(recognizer, samples, monkeypatch, mode, stage1, margin,
                                  expect_stage, expect_reason):
    s = samples[0]
    cl = recognizer.classifier_
    monkeypatch.setattr(cl, 'mode', mode)
    monkeypatch.setattr(cl, 'relative_threshold_', 100.0)   # thesis value, log = 4.6
    scores = (-np.inf, -np.inf) if stage1 is None else (0.0, -margin)
    monkeypatch.setattr(cl.stage1.graph_, 'classify_run', _fake_stage1(stage1, margin, scores))
    d = recognizer.classify_sequence(s.skeleton.times, s.skeleton.positions)
    assert d.stage == expect_stage and d.reason.endswith(expect_reason)
    if expect_stage == 2:
        assert d.label == s.label and d.stage1_label == (stage1 or 'unknown')
    elif stage1 is None:
        assert d.label == 'unknown' and d.confidence == 0.0   # never mapped to a class
    else:
        assert d.label == stage1


def test_infinite_threshold_routes_every_run_to_stage_two(recognizer, samples, monkeypatch):
    s = samples[0]
    monkeypatch.setattr(recognizer.classifier_, 'relative_threshold_', math.inf)
    monkeypatch.setattr(recognizer.classifier_.stage1.graph_, 'classify_run',
                        _fake_stage1('raise_left', math.inf, (0.0, -np.inf)))
    d = recognizer.classify_sequence(s.skeleton.times, s.skeleton.positions)
    assert d.stage == 2 and d.reason.endswith('+routed') and d.stage1_label == 'raise_left'
    assert d.label == s.label


def test_routing_is_calibrated_on_inner_folds(recognizer, samples):
    cv = recognizer.classifier_.routing_cv_
    # 4 subjects -> 3 folds by subject; every training run decided once, held out
    assert cv['by'] == 'subject' and cv['folds'] == 3 and cv['runs'] == len(samples)
    assert set(cv['accuracy']) == {'1', '10', '100', '1000', '10000', '1e+06', 'inf'}
    best = max(cv['accuracy'].values())
    threshold = recognizer.classifier_.relative_threshold_
    chosen = 'inf' if math.isinf(threshold) else f'{threshold:g}'
    assert cv['accuracy'][chosen] == best
    # ties go to the smallest threshold, i.e. the most stage-1 decisions
    assert all(cv['accuracy'][k] < best for k in list(cv['accuracy'])[:list(cv['accuracy'])
                                                                     .index(chosen)])
    fixed = OnlineRecognizer(_config(routing={'method': 'threshold',
                                              'relative_threshold': 30.0})).fit(samples)
    assert fixed.classifier_.relative_threshold_ == 30.0 and fixed.classifier_.routing_cv_ is None


def test_segmentation_is_calibrated_on_inner_fold_streams(recognizer, samples, tmp_path):
    seg = recognizer.segmenter_
    cv = seg.segmentation_cv_
    assert cv['by'] == 'subject' and cv['folds'] == 3 and cv['objective'] == 'stream_f1'
    # every n_edge x confirm_windows x min_run_windows candidate was replayed
    assert len(cv['stream_f1']) == 3 * 2 * 3
    best = max(cv['stream_f1'].values())
    ch = cv['chosen']
    key = f"{ch['n_edge']}/{ch['confirm_windows']}/{ch['min_run_windows']}"
    assert cv['stream_f1'][key] == best
    assert (seg.n_edge_, seg.confirm_windows_, seg.min_run_windows_) == \
        (ch['n_edge'], ch['confirm_windows'], ch['min_run_windows'])
    # ties go to the earlier candidates (the thesis' n_edge 3 comes first)
    order = list(cv['stream_f1'])
    assert all(cv['stream_f1'][k] < best for k in order[:order.index(key)])
    # the synthetic clips hold 3 rest windows at each end: a 1-window edge leaves the
    # neutral SVM blind to the rest between actions in a stream
    assert cv['stream_f1']['1/2/2'] < best - 0.3
    assert seg.n_edge_ in (2, 3)
    # the live session uses the fitted values, an override still wins
    session = recognizer.new_session()
    assert (session.confirm_windows, session.min_run_windows) == \
        (seg.confirm_windows_, seg.min_run_windows_)
    assert recognizer.new_session(confirm_windows=5).confirm_windows == 5
    info = recognizer.train_info_
    assert (info['n_edge'], info['confirm_windows']) == (ch['n_edge'], ch['confirm_windows'])
    seg2 = OnlineRecognizer.load(recognizer.save(tmp_path / 'm.npz')).segmenter_
    assert seg2.segmentation_cv_ == cv
    assert (seg2.n_edge_, seg2.confirm_windows_, seg2.min_run_windows_) == \
        (seg.n_edge_, seg.confirm_windows_, seg.min_run_windows_)
    fixed = OnlineRecognizer(_config(segmentation={
        'n_edge': 2, 'n_edge_candidates': (), 'confirm_candidates': (),
        'min_run_candidates': (), 'confirm_windows': 3,
        'split_level_candidates': ()})).fit(samples).segmenter_
    assert (fixed.n_edge_, fixed.confirm_windows_, fixed.min_run_windows_) == (2, 3, 2)
    assert fixed.segmentation_cv_ is None
    with pytest.raises(ConfigError, match='segmentation.n_edge_candidates'):
        _config(segmentation={'n_edge_candidates': (2, -1)}).validate()
    with pytest.raises(ConfigError, match='segmentation.confirm_candidates'):
        _config(segmentation={'confirm_candidates': (0,)}).validate()


def test_stage2_arm_grid_streams_and_round_trips(samples, tmp_path):
    from mhstp_ros.core.mhstp import arm_grid, short_mhstps
    from mhstp_ros.online.windows import WindowStage
    # a coarser arm grid than the default 20^3: its cells reach the streamed windows
    rec = OnlineRecognizer(_config(stage2={'features': 'superposed',
                                           'arm_grid': {'enabled': True, 'cells': 16}},
                                   segmentation={'n_edge_candidates': ()})).fit(samples)
    s = samples[0]
    wins, _, _ = rec.sample_windows(s.skeleton.times, s.skeleton.positions)
    assert all(len(w.extra) == 1 and w.extra[0].shape == (16, 16, 16) for w in wins)
    # the arm windows are the arm grid's short MH-STPs of the same frames (causal
    # normalisation differs from batch only in the yaw estimate: compare with yaw off); the
    # window stage works on its own, here with the model's bone lengths
    grid = rec.windows_.mhstp_config_
    no_yaw = dataclasses.replace(grid, normalization=dataclasses.replace(
        grid.normalization, yaw='none'))
    plain = WindowStage(rec.config.windows, no_yaw, arm_grid=True, arm_cells=16).fit(
        [s.skeleton.positions])
    plain.bone_lengths_ = rec.windows_.bone_lengths_
    wins2, _, _ = plain.sample_windows(s.skeleton.times, s.skeleton.positions)
    batch = short_mhstps(s.skeleton.positions, arm_grid(no_yaw, cells=16, segments=1), 5,
                         bone_lengths=rec.windows_.bone_lengths_)
    np.testing.assert_array_equal(np.stack([w.extra[0] for w in wins2]), batch)
    # stage 2 sees both blocks, each unit norm
    stage2 = rec.classifier_.stage2
    v = stage2.vector([w.raw for w in wins], [w.n_frames for w in wins],
                      [w.extra for w in wins])
    n_body = 3 * 15 ** 3                # the 30^3 windows pooled by stage2.pool=2
    assert v.shape == (n_body + 5 * 16 ** 3,)
    assert np.linalg.norm(v[:n_body]) == pytest.approx(1.0)
    assert np.linalg.norm(v[n_body:]) == pytest.approx(1.0)
    with pytest.raises(ConfigError, match='arm-grid window'):
        stage2.vector([w.raw for w in wins], [w.n_frames for w in wins], [])
    pos, times, truth = _stream(np.random.default_rng(12))
    rec.classifier_.relative_threshold_ = math.inf          # every live run through stage 2
    out = _run(rec.new_session(), pos, times)
    assert [d.label for d in out] == [lab for lab, _, _ in truth]
    assert all(d.stage == 2 for d in out)
    rec2 = OnlineRecognizer.load(rec.save(tmp_path / 'arm.npz'))
    assert rec2.config.stage2.arm_grid == rec.config.stage2.arm_grid
    assert rec2.windows_.extra_grids_ == rec.windows_.extra_grids_
    assert _run(rec2.new_session(), pos, times) == out


def test_segmentation_calibration_with_few_subjects(samples):
    # two training people: two subject folds, one held out in turn
    two = [dataclasses.replace(s, subject=str(i % 2)) for i, s in enumerate(samples)]
    seg = OnlineRecognizer(_config(routing={'method': 'threshold'})).fit(two).segmenter_
    cv = seg.segmentation_cv_
    assert (cv['by'], cv['folds']) == ('subject', 2)
    assert len(cv['stream_f1']) == 3 * 2 * 3            # n_edge x confirm x min_run
    assert (seg.n_edge_, seg.confirm_windows_, seg.min_run_windows_) == \
        tuple(cv['chosen'][k] for k in ('n_edge', 'confirm_windows', 'min_run_windows'))
    # one person: no held-out person, the configured values, and the model says why
    one = [dataclasses.replace(s, subject='p') for s in samples]
    seg1 = OnlineRecognizer(_config(routing={'method': 'threshold'},
                                    segmentation={'n_edge': 2})).fit(one).segmenter_
    assert (seg1.n_edge_, seg1.confirm_windows_, seg1.min_run_windows_) == (2, 2, 2)
    assert seg1.segmentation_cv_['by'] == 'none'
    assert 'one training subject' in seg1.segmentation_cv_['note']


def test_fitted_threshold_survives_save_load(recognizer, tmp_path, monkeypatch):
    from mhstp_ros.io import model_files as model_io
    for thr in (math.inf, 1e4):
        monkeypatch.setattr(recognizer.classifier_, 'relative_threshold_', thr)
        rec2 = OnlineRecognizer.load(recognizer.save(tmp_path / f'm{thr}.npz'))
        assert rec2.classifier_.relative_threshold_ == thr
    # a file without the fitted threshold or its report is refused, not given a default
    arrays, meta = model_io.load_model(tmp_path / f'm{1e4}.npz', 'mhstp-online')
    no_report = model_io.save_model(tmp_path / 'no_report.npz', arrays,
                                    {**meta, 'routing': {}})
    with pytest.raises(ModelError, match=r'no_report.npz: .*routing__routing_cv_'):
        OnlineRecognizer.load(no_report)
    del arrays['routing__relative_threshold_']
    no_threshold = model_io.save_model(tmp_path / 'no_thr.npz', arrays, meta)
    with pytest.raises(ModelError, match=r'no_thr.npz: .*routing__relative_threshold_'):
        OnlineRecognizer.load(no_threshold)


def _forward_both(n, rng):
    """Both arms raised forward to the horizontal and lowered: never in the training set."""
    pos = _rest(n, rng)
    ang = (math.pi / 2) * np.sin(np.linspace(0, math.pi, n))
    for side in ('right', 'left'):
        sh = REST[JOINT_INDEX[f'shoulder_{side}']]
        for name, r in (('elbow', 0.27), ('wrist', 0.52), ('hand', 0.6)):
            j = JOINT_INDEX[f'{name}_{side}']
            pos[:, j, 0] = sh[0] - r * np.sin(ang)        # the body faces -x
            pos[:, j, 1] = sh[1]
            pos[:, j, 2] = sh[2] - r * np.cos(ang)
    return pos


def test_novelty_stage1_rule_and_off_by_default(recognizer, samples, monkeypatch):
    s = samples[3]
    cl = recognizer.classifier_
    assert recognizer.config.novelty.enabled is False and cl.novelty.config.enabled is False
    d = recognizer.classify_sequence(s.skeleton.times, s.skeleton.positions)
    assert d.label == s.label and d.rejected_label == ''
    # a run stage 1 decides is rejected by the stage-1 score rule
    monkeypatch.setattr(cl, 'relative_threshold_', 1.0)
    monkeypatch.setattr(cl.novelty, 'config', NoveltyConfig(enabled=True))
    monkeypatch.setattr(cl.stage1, 'novelty_threshold_', 1e9)
    d = recognizer.classify_sequence(s.skeleton.times, s.skeleton.positions)
    assert d.stage == 1 and d.label == 'unknown' and d.reason.endswith('+novelty')
    assert d.rejected_label == s.label


@pytest.fixture(scope='module')
def routed(samples):
    """Every run to stage 2, novelty rejection on."""
    return OnlineRecognizer(_config(routing={'method': 'threshold',
                                             'relative_threshold': math.inf},
                                    novelty={'enabled': True, 'quantile': 0.05})).fit(samples)


def test_stage2_novelty_rejects_an_untrained_action_and_keeps_trained_ones(routed, samples):
    rng = np.random.default_rng(42)
    novelty = routed.classifier_.novelty
    assert 0.0 < novelty.threshold() < 1.0
    # one held-out (other-subject) familiarity per training clip; the threshold is their
    # 5 % quantile
    assert len(novelty.held_) == len(samples)
    assert np.mean(novelty.held_ < novelty.threshold()) <= 0.05
    assert novelty.threshold(0.5) > novelty.threshold()
    with pytest.raises(ConfigError, match='quantile'):
        novelty.threshold(1.5)
    assert novelty.ref_.shape == (len(samples), routed.config.stage2.reduction.n_components)
    known = [_sample(side, i, rng) for side in ('right', 'left') for i in range(20, 24)]
    ds = [routed.classify_sequence(s.skeleton.times, s.skeleton.positions) for s in known]
    assert all(d.stage == 2 and np.isfinite(d.familiarity) for d in ds)
    assert sum(d.label == s.label for d, s in zip(ds, known, strict=True)) >= 7
    novel = []
    for _ in range(4):
        pos = np.concatenate([_rest(15, rng), _forward_both(30, rng), _rest(15, rng)])
        novel.append(routed.classify_sequence(np.arange(len(pos)) / FPS, _to_sensor(pos)))
    assert all(d.label == 'unknown' and d.reason.endswith('+novelty') for d in novel)
    assert all(d.rejected_label in routed.classes_ for d in novel)
    assert max(d.familiarity for d in novel) < min(d.familiarity for d in ds)


def test_novelty_reference_round_trips_and_a_file_without_it_is_refused(routed, tmp_path):
    from mhstp_ros.io import model_files as model_io
    path = routed.save(tmp_path / 'n.npz')
    back = OnlineRecognizer.load(path)
    a, b = routed.classifier_.novelty, back.classifier_.novelty
    np.testing.assert_array_equal(b.ref_, a.ref_)
    np.testing.assert_array_equal(b.held_, a.held_)
    assert b.threshold() == a.threshold() and b.config == a.config
    assert math.isinf(back.config.routing.relative_threshold)     # saved as 'inf'
    arrays, meta = model_io.load_model(path, 'mhstp-online')
    del arrays['novelty__ref_']
    with pytest.raises(ModelError, match=r'old.npz: model file lacks the array '
                                         r"'novelty__ref_'"):
        OnlineRecognizer.load(model_io.save_model(tmp_path / 'old.npz', arrays, meta))


def test_mode2_fits_and_has_no_zero_transitions(samples):
    rec = OnlineRecognizer(_config(mode='2')).fit(samples)
    assert np.all(rec.classifier_.stage1.graph_.transmat_ > 0)
    rng = np.random.default_rng(8)
    s = _sample('left', 0, rng)
    assert rec.classify_sequence(s.skeleton.times, s.skeleton.positions).label == s.label


def test_time_windows_for_a_5hz_driver():
    # 5 Hz (every 6th frame of 30 fps): 1/6 s windows of 2 frames each, 30 rest frames
    # (5 at 5 Hz, 2 windows) before and after every training action
    rng = np.random.default_rng(11)
    sub = []
    for side in ('right', 'left'):
        for i in range(20):
            s = _sample(side, i, rng, rest=30)
            sub.append(Sample(s.sequence_id, s.label, SkeletonSequence(
                s.skeleton.times[::6], s.skeleton.positions[::6])))
    rec = OnlineRecognizer(_config(windows={'seconds': 1 / 6}, segmentation={'n_edge': 2},
                                   graph={'n_poses': 4})).fit(sub)
    pos, times, truth = _stream(np.random.default_rng(9), ('right', 'left'))
    out = _run(rec.new_session(), pos[::6], times[::6])
    assert [d.label for d in out] == [lab for lab, _, _ in truth]


def test_save_load_round_trip(recognizer, tmp_path):
    path = recognizer.save(tmp_path / 'online.npz')
    rec2 = OnlineRecognizer.load(path)
    pos, times, _ = _stream(np.random.default_rng(10))
    a = _run(recognizer.new_session(), pos, times)
    b = _run(rec2.new_session(), pos, times)
    assert a == b and len(a) == 3
    with np.load(path, allow_pickle=False) as npz:
        assert all(npz[k].dtype != object for k in npz.files)
    with pytest.raises(ModelError):
        OnlineRecognizer.load(tmp_path / 'missing.npz')


def test_each_stage_runs_on_its_own_and_their_chain_is_the_session(recognizer, tmp_path):
    # what a node wrapping one stage does: windows -> neutral SVM and run tracker -> run
    # classifier, each taken from a loaded model file
    rec = OnlineRecognizer.load(recognizer.save(tmp_path / 'stages.npz'))
    windows, seg, cl = rec.windows_, rec.segmenter_, rec.classifier_
    pos, times, truth = _stream(np.random.default_rng(13))
    engine = windows.new_engine()
    tracker = seg.new_tracker(context=rec.config.stage2.context, keep_frames=True)

    def decide(runs):
        return [cl.decide(r.vecs, r.raws, r.n_frames, body=r.body, t_start=r.t_start,
                          t_end=r.t_end, t_decided=r.t_decided, reason=r.reason,
                          extras=r.extras, positions=r.positions())
                for r in runs if not r.short]

    out = []
    for t, p in zip(times, pos, strict=True):
        win = engine.push(0, t, p)
        if win is not None:
            vec = windows.vector(win.raw)
            neutral = bool(seg.neutral_windows(vec[None])[0])
            out += decide(tracker.push_window(0, win, vec, neutral))
    out += decide(tracker.flush(times[-1]))
    assert [d.label for d in out] == [lab for lab, _, _ in truth]
    assert out == _run(recognizer.new_session(), pos, times)


def test_errors(samples):
    with pytest.raises(ModelError, match='not trained'):
        OnlineRecognizer().new_session()
    with pytest.raises(ConfigError, match='mode'):
        OnlineRecognizer(OnlineConfig(mode='4')).fit(samples)
    with pytest.raises(ConfigError, match='ground-truth'):
        OnlineRecognizer(_config(segmentation={'labels': 'ground-truth'})).fit(samples)
    with pytest.raises(ConfigError, match='no training samples'):
        OnlineRecognizer(_config()).fit([])


def test_labels_that_leave_no_action_windows_are_a_clear_error():
    # synthetic clips of exactly 12 windows (one of 13), n_edge 6: the edge rule calls every
    # window neutral but one, too little for the action graph (as long time windows on
    # short clips do); a clear ConfigError, not a GaussianMixture traceback
    rng = np.random.default_rng(5)
    clips = []
    for i in range(8):
        side = ('right', 'left')[i % 2]
        pos = np.concatenate([_rest(15, rng), _raise(side, 35 if i == 0 else 30, rng),
                              _rest(15, rng)])
        seq = SkeletonSequence(np.arange(len(pos)) / FPS, _to_sensor(pos))
        clips.append(Sample(f'{side}{i}', LABELS[side], seq, subject=str(i % 4 + 1)))
    cfg = _config(segmentation={'n_edge': 6, 'n_edge_candidates': (),
                                'confirm_candidates': (), 'min_run_candidates': ()},
                  routing={'method': 'threshold'})
    with pytest.raises(ConfigError, match=r'only 1 of 97 training windows are non-neutral'):
        OnlineRecognizer(cfg).fit(clips)


def test_match_decisions_and_stream_building(samples):
    from mhstp_ros.evaluation.online import StreamResult
    from mhstp_ros.online.streams import concatenate_samples, match_decisions

    def dec(label, a, b, t):
        return Decision(0, label, 0.9, 1, a, b, t, 5.0, 4, label, 'neutral')

    truth = [('a', 0.0, 1.0), ('b', 2.0, 3.0), ('a', 4.0, 5.0)]
    ds = [dec('a', 0.2, 0.9, 1.1), dec('b', 0.5, 0.8, 1.0), dec('b', 2.1, 2.9, 3.2),
          dec('unknown', 4.1, 4.5, 4.7), dec('a', 0.3, 0.7, 1.0)]
    matches, fp, missed = match_decisions(ds, truth)
    assert [(i, j) for i, j, _ in matches] == [(0, 0), (2, 1)]
    assert matches[0][2] == pytest.approx(0.1) and fp == [1, 3, 4] and missed == [2]
    r = StreamResult('t', '3b')
    r.add(ds, truth, np.zeros(10))
    pc = r.per_class()
    assert pc['a']['recall'] == 0.5 and pc['a']['precision'] == 0.5
    assert pc['b']['precision'] == 0.5 and r.n_unknown == 1
    assert r.per_class(tolerance=0.15)['b']['recall'] == 0.0   # 0.2 s late
    stream = concatenate_samples(samples[:3], gap_s=1.0, fps=FPS)
    assert len(stream.truth) == 3 and np.all(np.diff(stream.sequence.times) > 0)
    for (_, a, b), s in zip(stream.truth, samples[:3], strict=True):
        assert b - a == pytest.approx(s.skeleton.times[-1] - s.skeleton.times[0])


def test_sample_windows_bounds_after_a_gap_reset(recognizer, samples):
    # A 5 s gap after frame 37 resets the engine: frames 35-36 form a partial window that is
    # dropped, so the next window must start at frame 37, not at 35.
    s = samples[0]
    times = s.skeleton.times.copy()
    times[37:] += 5.0
    wins, bounds, rejected = recognizer.sample_windows(times, s.skeleton.positions)
    assert rejected == 0 and len(wins) == len(bounds) > 8
    for w, (a, b) in zip(wins, bounds, strict=True):
        assert b - a == w.n_frames
        assert times[a] == w.t_start and times[b - 1] == w.t_end
    assert 37 in bounds[:, 0] and 35 not in bounds[:, 0]


def test_neutral_report_accepts_intervals_open_on_one_side():
    """skeleton-csv allows start_s without end_s (and vice versa); the report must not crash."""
    from mhstp_ros.core.skeleton import Dataset
    from mhstp_ros.evaluation.online import neutral_report

    rng = np.random.default_rng(3)
    samples = []
    for side in ('right', 'left'):
        for i in range(8):
            s = _sample(side, i, rng)
            t = s.skeleton.times
            one_side = {'start_s': float(t[15])} if i % 2 else {'end_s': float(t[-15])}
            samples.append(dataclasses.replace(s, **one_side))
    reports = neutral_report(Dataset('synthetic', samples), 'cross-subject', _config(),
                             methods=('auto',))
    (rep,) = reports
    assert set(rep.agreement) == {'auto', 'motion', 'ground-truth'}
    assert rep.n_windows > 0 and all(0.0 <= v <= 100.0 for v in rep.agreement.values())


def test_run_windows_are_kept_compactly_and_losslessly():
    from mhstp_ros.online.windows import compact_window
    raw = np.array([[0.0, 99.0], [100.0, 3.0]], dtype=np.float32)
    small = compact_window(raw)
    assert small.dtype == np.uint8 and np.array_equal(small, raw)
    for other in (raw - 5.0, raw + 0.5, raw * 3.0):     # negative, fractional, > 255
        assert compact_window(other) is other


def test_batch_stage2_is_the_offline_recognizer_on_the_run_frames(recognizer, samples):
    c = recognizer.config
    assert c.stage2.features == 'batch' and c.stage2.context == 2
    m2 = recognizer.classifier_.stage2.model_
    assert [str(x) for x in m2.classes_] == recognizer.classes_
    # the offline representation of the run: 15^3 x 3 body grid, the 20^3 x 5 arm grid and
    # the 6 x 10^3 x 3 motion-direction grid of the arms, then the trajectory view (16 steps
    # of positions and velocities of 20 joints)
    assert m2.featurizer_.n_mhstp_features == 3 * 15 ** 3 + 5 * 20 ** 3 + 6 * 3 * 10 ** 3
    assert m2.featurizer_.n_trajectory_features == 2 * 16 * 20 * 3
    assert m2.trajectory_reducer_.n_features_in_ == 2 * 16 * 20 * 3
    assert [g.directions for g in m2.featurizer_.grids] == [0, 0, 6]
    assert m2.classifier == 'rbf'


def test_batch_stage2_recognizer_is_built_as_the_offline_configuration_builds_one(recognizer):
    from mhstp_ros.offline.config import (
        ClassifierConfig,
        FrameMatchingConfig,
        TrajectoryConfig,
    )
    from mhstp_ros.offline.recognizer import OfflineRecognizer
    from mhstp_ros.online.config import Stage2Config
    from mhstp_ros.online.stage2 import BatchStage2
    s2 = Stage2Config(classifier=ClassifierConfig(kind='svm', C=3.0),
                      trajectory=TrajectoryConfig(enabled=False),
                      frames=FrameMatchingConfig(enabled=True, steps=24))
    grid, bones = recognizer.windows_.mhstp_config_, recognizer.windows_.bone_lengths_
    model = BatchStage2(s2).new_model(grid, bones)
    offline = OfflineRecognizer.from_config(s2.offline_config(grid))
    # the same settings, except that the bone lengths are the window stage's, not learned
    settings = {k: v for k, v in vars(model).items() if not k.endswith('_')}
    assert settings == {**vars(offline), 'learn_sizes': False}
    assert model.config == dataclasses.replace(grid, cells=15, segments=3, soft=0.6)
    assert (model.trajectory_steps, model.frame_steps, model.classifier_params) == \
        (0, 24, {'C': 3.0})
    np.testing.assert_array_equal(model.featurizer_.bone_lengths_, bones)
    # the reduced dimension is capped by the training rows
    assert BatchStage2(s2).new_model(grid, bones, n_rows=12).n_components == 11


def _segmented_stage2_frames(recognizer, s):
    """(decision, frames stage 2 saw, windows, non-neutral window indices) of sample s."""
    wins, _, _ = recognizer.sample_windows(s.skeleton.times, s.skeleton.positions)
    vecs = np.stack([recognizer.window_vector(w.raw) for w in wins])
    keep = np.flatnonzero(~recognizer.neutral_windows(vecs))
    seen = {}
    cl = recognizer.classifier_
    real = cl.stage2.vector

    def spy(positions):
        seen['positions'] = positions
        return real(positions)

    cl.relative_threshold_, saved = math.inf, cl.relative_threshold_
    cl.stage2.vector = spy
    try:
        d = recognizer.classify_windows(wins, vecs)
    finally:
        del cl.stage2.vector
        cl.relative_threshold_ = saved
    return d, seen['positions'], wins, keep


@pytest.mark.parametrize('context, confirm', [(None, None), (3, 2), (1, 3)])
def test_segmented_stage2_gets_the_run_with_the_live_context(recognizer, samples, monkeypatch,
                                                             context, confirm):
    if context is not None:
        c = recognizer.config
        monkeypatch.setattr(recognizer, 'config', dataclasses.replace(
            c, stage2=dataclasses.replace(c.stage2, context=context)))
        monkeypatch.setattr(recognizer.segmenter_, 'confirm_windows_', confirm)
    s = samples[3]
    d, frames, wins, keep = _segmented_stage2_frames(recognizer, s)
    assert d.stage == 2 and d.label == s.label
    # the run's frames, stage2_context windows before it and, as a live session has when
    # it decides, at most the confirming windows after it, exactly as recorded
    ctx = recognizer.config.stage2.context
    after = min(ctx, recognizer.segmenter_.confirm_windows_)
    assert keep[0] - ctx >= 0 and keep[-1] + after < len(wins)     # the clip has room
    i0 = int(np.searchsorted(s.skeleton.times, wins[keep[0] - ctx].t_start))
    i1 = int(np.searchsorted(s.skeleton.times, wins[keep[-1] + after].t_end, side='right'))
    np.testing.assert_array_equal(frames, s.skeleton.positions[i0:i1])
    # and the label is what the offline recognizer says of those frames
    m2 = recognizer.classifier_.stage2.model_
    assert d.label == m2.predict_features(m2.featurizer_.transform_positions(
        [s.skeleton.positions[i0:i1]]))[0]


def test_live_batch_stage2_gets_the_run_with_context(recognizer, monkeypatch):
    pos, times, truth = _stream(np.random.default_rng(21))
    seen = []
    real = OnlineRecognizer.decide

    def spy(self, *args, **kw):
        seen.append(kw['positions'])
        return real(self, *args, **kw)

    monkeypatch.setattr(OnlineRecognizer, 'decide', spy)
    monkeypatch.setattr(recognizer.classifier_, 'relative_threshold_', math.inf)
    out = _run(recognizer.new_session(), pos, times)
    assert [d.label for d in out] == [lab for lab, _, _ in truth]
    assert all(d.stage == 2 for d in out)
    ctx = recognizer.config.stage2.context
    after = min(ctx, recognizer.segmenter_.confirm_windows_)
    for d, frames in zip(out, seen, strict=True):
        # frames from stage2_context windows before the run to the confirming windows after
        # it (at most stage2_context of them), 5 frames per window
        i0 = int(round(d.t_start * FPS)) - 5 * ctx
        i1 = int(round(d.t_end * FPS)) + 1 + 5 * after
        np.testing.assert_array_equal(frames, pos[i0:i1])


def test_short_runs_with_a_kept_label_are_not_dropped(recognizer, monkeypatch):
    pos, times, truth = _stream(np.random.default_rng(23))
    monkeypatch.setattr(recognizer.classifier_, 'relative_threshold_', math.inf)
    # every action of this stream is shorter than a min_run_windows of 50 windows
    plain = recognizer.new_session(min_run_windows=50)
    assert _run(plain, pos, times) == [] and plain.n_discarded_runs == 3
    keep = recognizer.new_session(min_run_windows=50, keep_short_labels=['raise_left'])
    out = _run(keep, pos, times)
    assert [d.label for d in out] == ['raise_left']
    assert out[0].reason.endswith('+short') and keep.n_kept_short_runs == 1
    assert keep.n_discarded_runs == 2             # the two raise_right runs
    # the kept decision is the one the run would have had with min_run_windows 1
    full = _run(recognizer.new_session(min_run_windows=1), pos, times)
    left = [d for d in full if d.label == 'raise_left']
    assert len(left) == 1 and left[0].t_start == out[0].t_start
    assert left[0].confidence == out[0].confidence


def test_a_short_novelty_rejected_run_of_a_kept_label_is_not_dropped(routed, monkeypatch):
    pos, times, truth = _stream(np.random.default_rng(23))
    monkeypatch.setattr(routed.classifier_.novelty, 'held_', np.array([2.0]))  # > any cosine
    keep = routed.new_session(min_run_windows=50, keep_short_labels=['raise_left'])
    out = _run(keep, pos, times)
    # the raise_left run is kept although its label became unknown; raise_right is dropped
    assert [(d.label, d.rejected_label) for d in out] == [('unknown', 'raise_left')]
    assert out[0].reason.endswith('+novelty+short') and keep.n_discarded_runs == 2


def test_superposed_stage2_is_still_available(samples, tmp_path):
    from mhstp_ros.online.stage2 import SuperposedStage2
    rec = OnlineRecognizer(_config(stage2={'features': 'superposed',
                                           'classifier': {'kind': 'svm', 'C': 3.0},
                                           'arm_grid': {'enabled': False}},
                                   segmentation={'n_edge_candidates': ()})).fit(samples)
    assert isinstance(rec.classifier_.stage2, SuperposedStage2)
    assert rec.classifier_.stage2.classifier_.C == 3.0
    assert rec.windows_.new_engine().keep_frames is False
    pos, times, truth = _stream(np.random.default_rng(22))
    rec.classifier_.relative_threshold_ = math.inf
    out = _run(rec.new_session(), pos, times)
    assert [d.label for d in out] == [lab for lab, _, _ in truth]
    rec2 = OnlineRecognizer.load(rec.save(tmp_path / 'sup.npz'))
    assert rec2.config.stage2.features == 'superposed'
    assert _run(rec2.new_session(), pos, times) == out
    with pytest.raises(ConfigError, match='stage2.features'):
        _config(stage2={'features': 'both'}).validate()
    # a batch model refuses windows that come without their frames
    batch = OnlineRecognizer(_config(segmentation={'n_edge_candidates': ()})).fit(
        samples[:8] + samples[10:18])
    win = rec.sample_windows(samples[0].skeleton.times, samples[0].skeleton.positions)[0][0]
    with pytest.raises(ConfigError, match='frames'):
        batch.new_session().push_window(0, win)
    with pytest.raises(ConfigError, match='stage2.context'):
        _config(stage2={'context': -1}).validate()


def test_config_round_trips_and_a_model_file_missing_a_field_is_refused(recognizer, tmp_path):
    from mhstp_ros.io import model_files as model_io
    from mhstp_ros.online.config import preset
    cfg = OnlineConfig()
    assert OnlineConfig.from_dict(cfg.to_dict()) == cfg
    # the nested stage-2 sections too, an unset classifier C (null) included
    varied = _config(stage2={'classifier': {'kind': 'svm', 'C': None},
                             'frames': {'enabled': True, 'steps': 24},
                             'arm_grid': {'cells': 16}})
    for c in (varied, preset('thesis')):
        assert OnlineConfig.from_dict(c.to_dict()) == c
    d = cfg.to_dict()
    del d['stage2']['trajectory']
    with pytest.raises(ConfigError, match=r'lacks stage2\.trajectory'):
        OnlineConfig.from_dict(d)
    d = cfg.to_dict()
    del d['stage2']['classifier']['C']
    with pytest.raises(ConfigError, match=r'lacks stage2\.classifier\.C'):
        OnlineConfig.from_dict(d)
    d = cfg.to_dict()
    d['graph']['reducer'] = 'ocl'
    with pytest.raises(ConfigError, match=r'has unknown graph\.reducer'):
        OnlineConfig.from_dict(d)
    # a model file whose config lacks a field, or that lacks a stage, is refused by name
    arrays, meta = model_io.load_model(recognizer.save(tmp_path / 'm.npz'), 'mhstp-online')
    old_cfg = {**meta['config'], 'stage2': {k: v for k, v in meta['config']['stage2'].items()
                                             if k != 'kinematics'}}
    old = model_io.save_model(tmp_path / 'old.npz', arrays, {**meta, 'config': old_cfg})
    with pytest.raises(ModelError, match=r'old.npz: online config lacks stage2\.kinematics'):
        OnlineRecognizer.load(old)
    no_stage = model_io.save_model(tmp_path / 'part.npz', arrays,
                                   {k: v for k, v in meta.items() if k != 'stage1'})
    with pytest.raises(ModelError, match=r"part.npz: model metadata lacks the 'stage1' stage"):
        OnlineRecognizer.load(no_stage)


def test_presets_and_validation_name_the_field():
    from mhstp_ros.online.config import PRESETS, preset
    assert OnlineConfig() == PRESETS['default'] == preset('default')
    t = preset('thesis').validate()
    assert t == PRESETS['thesis'] and t is not PRESETS['thesis']
    # thesis 6.3: 5-frame windows on 10^3, 15-D graph with 45 poses, threshold 100, stage 2
    # the superposed run (10^3 x 1) with OCL 40-D and mean cosine
    assert (t.windows.frames, t.windows.cells, t.windows.pool) == (5, 10, 1)
    assert (t.graph.dim, t.graph.n_poses, t.segmentation.neutral_dim) == (15, 45, 20)
    assert (t.routing.method, t.routing.relative_threshold) == ('threshold', 100.0)
    s2 = t.stage2
    assert (s2.features, s2.reduction.method, s2.reduction.n_components, s2.classifier.kind,
            s2.classifier.C, s2.segments, s2.soft, s2.pool, s2.arm_grid.enabled) == \
        ('superposed', 'ocl', 40, 'cosine', None, 1, 0.0, 1, False)
    with pytest.raises(ConfigError, match='unknown online preset'):
        preset('best')
    for section, field, value in (('windows', 'pool', 0), ('graph', 'decoder', 'fast'),
                                  ('routing', 'method', 'always'), ('novelty', 'quantile', 1.0)):
        with pytest.raises(ConfigError, match=rf'{section}\.{field}'):
            _config(**{section: {field: value}}).validate()
    # the stage-2 sections are validated by the offline dataclasses, keys named in full
    for values, key in (({'classifier': {'C': 0.0}}, r'stage2\.classifier\.C=0\.0'),
                        ({'classifier': {'kind': 'cosine'}}, r'stage2\.classifier\.C=10\.0'),
                        ({'classifier': {'kind': 'knn', 'C': None}},
                         r'stage2\.classifier\.kind must be one of'),
                        ({'reduction': {'method': 'lda'}}, r'stage2\.reduction\.method'),
                        ({'arm_grid': {'segments': 0}}, r'stage2\.arm_grid\.segments=0'),
                        ({'direction_grid': {'delay': 0}}, r'stage2\.direction_grid\.delay=0'),
                        ({'frames': {'steps': 2}}, r'stage2\.frames\.steps=2'),
                        ({'soft': 1.0}, r'stage2\.soft')):
        with pytest.raises(ConfigError, match=key):
            _config(stage2=values).validate()


def test_thesis_preset_trains_and_decides_a_stream(samples):
    from mhstp_ros.online.config import preset
    rec = OnlineRecognizer(preset('thesis')).fit(samples)
    assert rec.windows_.mhstp_config_.shape == (10, 10, 10)
    assert rec.segmenter_.segmentation_cv_ is None and rec.classifier_.routing_cv_ is None
    pos, times, truth = _stream(np.random.default_rng(31))
    out = _run(rec.new_session(), pos, times)
    assert [d.label for d in out] == [lab for lab, _, _ in truth]


def test_novelty_result_scores_rejections_and_auroc():
    from mhstp_ros.evaluation.online import NoveltyResult

    def dec(label, fam):
        return Decision(0, label, 0.5, 2, 0.0, 1.0, 1.0, 0.0, 3, reason='neutral+routed',
                        familiarity=fam)
    r = NoveltyResult('all', 'cross-subject', 1)
    truth = ['a', 'a', 'b', 'c', 'c']             # 'c' was left out of training
    r.add([dec('a', 0.9), dec('b', 0.8), dec('b', 0.7), dec('a', 0.4), dec('b', 0.75)],
          truth, ['c'], {0.05: 0.72, 0.5: 0.85})
    x = r.summary()
    # novel 0.4 and 0.75 vs known 0.9, 0.8, 0.7: 5 of the 6 pairs have the novel one lower
    assert x['auroc'] == pytest.approx(5 / 6)
    lo, hi = x['by_quantile'][0.05], x['by_quantile'][0.5]
    assert lo['novel_rejected'] == pytest.approx(50.0)         # 0.4 < 0.72, 0.75 is not
    assert lo['known_rejected'] == pytest.approx(100 / 3)      # the 0.7 one
    assert lo['known_accuracy'] == pytest.approx(100 / 3)      # only the first 'a' is right
    assert hi['novel_rejected'] == pytest.approx(100.0)
    assert hi['known_rejected'] == pytest.approx(200 / 3)
    assert r.n_novel_test == [2] and r.n_known_test == [3]


# ----------------------------------------------------------------- training phases, memo
def test_progress_reports_every_phase_once_in_order(samples):
    calls = []
    rec = OnlineRecognizer(_config()).fit(samples, progress=lambda *a: calls.append(a))
    ends = [(phase, done) for phase, done, total, _ in calls if done == total]
    assert [phase for phase, _ in ends] == list(PHASES)
    # the steps of a phase count up from 0 to its total, with growing times
    for name in PHASES:
        mine = [(done, total, sec) for phase, done, total, sec in calls if phase == name]
        done = [d for d, _, _ in mine]
        assert done == sorted(done) and done[-1] == mine[-1][1]
        assert all(b[2] >= a[2] for a, b in zip(mine, mine[1:], strict=False))
    features = [c for c in calls if c[0] == 'features']
    assert features[-1][2] == len(samples) and len(features) == len(samples) + 1
    assert list(rec.train_info_['phase_seconds']) == list(PHASES)
    assert all(v >= 0 for v in rec.train_info_['phase_seconds'].values())


def test_fixed_rules_report_the_calibration_phase_as_empty(samples):
    calls = []
    cfg = _config(mode='1', segmentation={'n_edge_candidates': (), 'confirm_candidates': (),
                                          'min_run_candidates': (),
                                          'split_level_candidates': ()})
    OnlineRecognizer(cfg).fit(samples, progress=lambda *a: calls.append(a))
    assert [c[:3] for c in calls if c[0] in ('calibration', 'routing')] == \
        [('calibration', 0, 0), ('routing', 0, 0)]


def _same_decisions(a, b):
    def same(x, y):
        if isinstance(x, float) and isinstance(y, float):
            return (math.isnan(x) and math.isnan(y)) or math.isclose(x, y, rel_tol=1e-9)
        return x == y
    return len(a) == len(b) and all(
        same(x, y) for da, db in zip(a, b, strict=True)
        for x, y in zip(dataclasses.astuple(da), dataclasses.astuple(db), strict=True))


def test_memoised_decisions_equal_fresh_ones(recognizer):
    """The run memo reads back what a fresh decision computes (synthetic stream)."""
    rng = np.random.default_rng(7)
    pos, times, _ = _stream(rng)
    fresh = _run(recognizer.new_session(), pos, times)
    fresh_short = _run(recognizer.new_session(min_run_windows=1), pos, times)
    cl = recognizer.classifier_
    cl.memo = {}
    try:
        first = _run(recognizer.new_session(), pos, times)
        again = _run(recognizer.new_session(min_run_windows=1), pos, times)
        n_memo = len(cl.memo)
    finally:
        cl.memo = None
    assert fresh and _same_decisions(first, fresh) and _same_decisions(again, fresh_short)
    # the runs both rules cut alike were decided once
    assert 0 < n_memo < len(first) + len(again)


def _rewrite_meta(path, meta):
    import json
    with np.load(path, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    data['__meta__'] = np.array(json.dumps(meta))
    np.savez(path, **data)


def test_confidence_calibration_round_trips_and_schema_3_files_load_uncalibrated(
        recognizer, samples, tmp_path):
    from mhstp_ros.io import model_files as model_io
    cl = recognizer.classifier_
    state = cl.confidence_
    # fitted on the routing calibration's held-out runs: every training run once
    assert state['report']['by'] == 'held_out_runs'
    assert state['report']['runs'] == cl.routing_cv_['runs'] == len(samples)
    assert {state['stage1']['method'], state['stage2']['method']} <= {'temperature', 'platt'}
    path = recognizer.save(tmp_path / 'c.npz')
    back = OnlineRecognizer.load(path)
    assert back.classifier_.confidence_ == state
    s = samples[0]
    a = recognizer.classify_sequence(s.skeleton.times, s.skeleton.positions)
    b = back.classify_sequence(s.skeleton.times, s.skeleton.positions)
    assert a == b and 0.0 <= a.confidence <= 1.0
    # a schema-3 file has no calibration: it loads with the training-fit temperatures
    _, meta = model_io.load_model(path, 'mhstp-online')
    old_meta = {**meta, 'schema_version': 3,
                'routing': {k: v for k, v in meta['routing'].items() if k != 'confidence_'}}
    _rewrite_meta(path, old_meta)
    old = OnlineRecognizer.load(path)
    maps = old.classifier_.confidence_
    assert maps['report']['by'] == 'none' and 'schema 3' in maps['report']['note']
    assert maps['stage1'] == {'method': 'identity', 'slope': 1.0, 'offset': 0.0,
                              'temperature': cl.stage1.temperature_}
    old.classifier_.trace = []
    c = old.classify_sequence(s.skeleton.times, s.skeleton.positions)
    (run,) = old.classifier_.trace
    assert c.confidence == pytest.approx(run.stage1_before if c.stage == 1
                                         else run.stage2_before)
    # a schema-4 file without it, or with a broken map, is refused by name
    _rewrite_meta(path, {**old_meta, 'schema_version': 4})
    with pytest.raises(ModelError, match=r'c.npz: model metadata lacks routing__confidence_'):
        OnlineRecognizer.load(path)
    bad = {**meta, 'routing': {**meta['routing'], 'confidence_': {
        **state, 'stage2': {**state['stage2'], 'temperature': -1.0}}}}
    _rewrite_meta(path, bad)
    with pytest.raises(ModelError, match=r'c.npz: routing__confidence_ \(stage2 confidence '
                                         r'map\): temperature must be > 0'):
        OnlineRecognizer.load(path)


def test_fixed_routing_keeps_the_training_fit_temperatures(samples):
    rec = OnlineRecognizer(_config(routing={'method': 'threshold'})).fit(samples)
    state = rec.classifier_.confidence_
    assert state['report']['by'] == 'none'
    assert state['stage1']['method'] == state['stage2']['method'] == 'identity'
    rec.classifier_.trace = []
    for s in samples[:4]:
        d = rec.classify_sequence(s.skeleton.times, s.skeleton.positions)
        run = rec.classifier_.trace[-1]
        assert d.confidence == pytest.approx(run.stage1_before if d.stage == 1
                                             else run.stage2_before)
        assert run.label == d.label and run.stage1_label == d.stage1_label
