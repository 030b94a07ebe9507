"""The fall rule (mhstp_ros.online.falls): SYNTHETIC falls and real non-fall clips.

No real dataset here has a fall: the falls are SYNTHETIC (mhstp_ros.io.datasets.synthetic_falls);
the false-alarm checks run on real KARD, UTD-MHAD and MSR Action3D clips of the classes that
come closest to a fall (sitting down, bending, picking up, squatting, lunging).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mhstp_ros.core.skeleton import JOINT_INDEX
from mhstp_ros.errors import ConfigError, DataError
from mhstp_ros.evaluation.falls import false_alarms, synthetic_falls
from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.io.datasets.synthetic_falls import KINDS, fall_scene
from mhstp_ros.online.falls import FallConfig, FallDetector, detect_falls, posture

IMPACT_KINDS = ('backwards', 'forwards', 'sideways', 'collapse')


@pytest.mark.parametrize('kind', IMPACT_KINDS)
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_a_synthetic_fall_alerts_once_within_a_second_of_the_impact(kind, seed):
    times, pos, t_floor = fall_scene(kind, seed=seed)
    events = detect_falls(times, pos)
    assert [e.kind for e in events] == ['impact']
    e = events[0]
    assert 0.0 <= e.t_detected - t_floor <= 1.0
    assert e.t_start < e.t_impact <= t_floor < e.t_detected
    assert e.peak_speed >= FallConfig().min_speed and e.head < FallConfig().down_head


def test_a_slow_slide_from_a_chair_alerts_as_down_after_lying_still():
    times, pos, t_floor = fall_scene('slide')
    events = detect_falls(times, pos)
    assert [e.kind for e in events] == ['down']
    assert events[0].peak_speed < FallConfig().min_speed      # no fast descent to see
    assert FallConfig().down_s <= events[0].t_detected - events[0].t_impact < 5.0


def test_tracking_lost_while_falling_is_a_lost_fall():
    times, pos, t_floor = fall_scene('backwards')
    cut = np.searchsorted(times, t_floor - 0.1)   # the tracker gives up just before the floor
    assert detect_falls(times[:cut], pos[:cut]) == []
    events = detect_falls(times[:cut], pos[:cut], lost_at_end=True)
    assert [e.kind for e in events] == ['lost']
    standing = np.searchsorted(times, 1.5)        # lost while standing: nothing
    assert detect_falls(times[:standing], pos[:standing], lost_at_end=True) == []


def test_a_person_who_gets_up_can_fall_again():
    times, pos, t_floor = fall_scene('forwards', lie_s=3.0)
    up = pos[: np.searchsorted(times, 1.5)]
    stream = np.concatenate([pos, up, pos])       # fall, stand up, fall again
    t = np.arange(len(stream)) / 30.0
    assert [e.kind for e in detect_falls(t, stream)] == ['impact', 'impact']


def test_bodies_are_independent_and_old_stamps_are_ignored():
    times, falling, _ = fall_scene('sideways', seed=3)
    _, other, _ = fall_scene('sideways', seed=4, stand_s=60.0)
    det = FallDetector()
    events = []
    for k, t in enumerate(times):
        events += det.push_frame(float(t), {7: falling[k], 8: other[k]})
        assert det.push(7, float(t), falling[k]) == []        # the same stamp again
    assert [(e.body, e.kind) for e in events] == [(7, 'impact')]
    assert det.judged(7) and det.judged(8) and not det.judged(9)
    assert det.forget(8, float(times[-1])) == []              # standing when lost


def test_a_skeleton_jumping_down_through_the_floor_is_a_tracking_error():
    # SYNTHETIC: a standing person whose whole skeleton drops by 0.6 m within 0.2 s and
    # stays there, as real trackers sometimes do (feet and all).
    times, pos, _ = fall_scene('backwards', stand_s=6.0, lie_s=0.0)
    stand = pos[: np.searchsorted(times, 3.0)]
    sunk = stand.copy()
    sunk[len(stand) // 2:, :, 2] -= 0.6
    det = FallDetector()
    events = [e for k, t in enumerate(np.arange(len(sunk)) / 30.0)
              for e in det.push(0, float(t), sunk[k])]
    assert events == [] and det.n_implausible > 0


def test_a_body_without_feet_or_ankles_is_not_judged():
    times, pos, _ = fall_scene('backwards')
    pos = pos.copy()
    legs = [JOINT_INDEX[j] for j in ('foot_left', 'foot_right', 'ankle_left', 'ankle_right')]
    pos[:, legs] = np.nan
    det = FallDetector()
    assert all(det.push(0, float(t), p) == [] for t, p in zip(times, pos, strict=True))
    assert not det.judged(0)


def test_posture_of_a_standing_and_a_lying_person():
    times, pos, t_floor = fall_scene('backwards', noise_m=0.0)
    p = posture(pos)
    floor = np.nanmin(p.feet_z)
    first, last = 0, len(times) - 1
    assert 0.85 < (p.head_z[first] - floor) / p.length[first] < 1.1
    assert 0.45 < (p.pelvis_z[first] - floor) / p.length[first] < 0.7
    assert p.tilt_deg[first] < 10 and p.tilt_deg[last] > 80
    assert (p.head_z[last] - floor) / p.length[first] < 0.15
    with pytest.raises(ConfigError, match=r'\(F, 20, 3\)'):
        posture(np.zeros((4, 15, 3)))


@pytest.mark.parametrize('change, match', [
    (dict(min_speed=0.0), 'min_speed must be a positive number'),
    (dict(down_head=float('nan')), 'down_head must be a positive number'),
    (dict(down_head=0.9), 'down_head .* must be below up_head'),
    (dict(confirm_share=1.5), 'confirm_share must be at most 1'),
])
def test_bad_thresholds_are_refused_naming_them(change, match):
    with pytest.raises(ConfigError, match=match):
        replace(FallConfig(), **change)


def test_unknown_synthetic_fall_kind_is_a_data_error():
    with pytest.raises(DataError, match='unknown synthetic fall'):
        fall_scene('trip')


def test_every_synthetic_kind_is_detected_by_the_evaluation():
    results = synthetic_falls(seeds=2)
    assert [r.kind for r in results] == list(KINDS)
    assert all(r.detected == r.scenes == 2 for r in results)


#: Real classes that come closest to a fall, per dataset.
CLOSE_CALLS = {
    'kard': ('sit_down', 'stand_up', 'bend', 'toss_paper'),
    'utd-mhad': ('squat', 'stand_to_sit', 'sit_to_stand', 'pick_up_and_throw', 'lunge',
                 'bowling'),
    'msr3d': ('bend', 'pick_up_and_throw', 'golf_swing'),
    'msrc12-p1': ('duck', 'bow', 'push_right'),
}
SPECS = {'kard': 'kard:', 'utd-mhad': 'utd-mhad:', 'msr3d': 'msr3d:'}
#: Each threshold of the impact rule loosened towards firing, one at a time: the real clips
#: keep a margin to every threshold (loosening all of them at once fires on one UTD-MHAD
#: pick-up, a margin the README states).
LOOSER = (FallConfig(down_head=0.5), FallConfig(down_pelvis=0.35), FallConfig(min_speed=1.0),
          FallConfig(confirm_s=0.4), FallConfig(confirm_share=0.5))


@pytest.mark.parametrize('name', sorted(CLOSE_CALLS))
def test_no_false_alarm_on_real_clips_that_come_close_to_a_fall(datasets, name):
    ds = load_dataset(SPECS.get(name) or str(datasets / 'MSRC-12'))
    samples = [s for s in ds.samples if s.label in CLOSE_CALLS[name]]
    assert {s.label for s in samples} == set(CLOSE_CALLS[name])
    for config in (None, *LOOSER):
        rows = false_alarms(samples, config)
        assert sum(r.clips for r in rows.values()) == len({s.sequence_id for s in samples})
        assert all(r.not_judged == 0 for r in rows.values())
        fired = {r.label: r.examples for r in rows.values() if r.n_alarms}
        assert fired == {}, f'{name} with {config}: {fired}'
