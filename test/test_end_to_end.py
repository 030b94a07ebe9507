"""End to end over DDS (loopback): an Azure Kinect bag of real recordings through the graph.

A rosbag2 bag of real held-out KARD recordings (subject 2; the model of the conftest
``kard_stage_model`` fixture is trained on subjects 1 and 3), several actions back to back
with two danger classes, is written in the Azure Kinect ROS driver's convention (32-joint
K4ABT markers in ``depth_camera_link``, what ``mhstp convert --convention azure`` writes)
and replayed by ``replay_node`` (``--wait-for-subscribers``) into ``skeleton_adapter`` with
``driver:=azure``: through the separate-process graph and through the composed graph
(``mhstp_pipeline``). A collector process records ``actions``, ``alerts`` and
``labelled_mhstp``. The reference is the pure core (:class:`RecognitionSession`) on exactly
the frames of the bag as the graph decodes them (:mod:`e2e_support`). Stamps are data
stamps, so the replay runs faster than real time and the decisions stay the same.

The last test SIGKILLs the segmenter in the middle of an action, starts it again and checks
what an integrator loses in the gap (see its docstring): the windows published while no
segmenter was subscribed, hence the actions overlapping the down time; every action after
the graph is back in step is decided and alerted as without the kill, nothing twice.
"""

from __future__ import annotations

import signal
import subprocess
import time

import e2e_support as e2e
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.dataset, pytest.mark.slow]

DANGER, GAP_S, RATE, SEQUENCES = e2e.DANGER, e2e.GAP_S, e2e.RATE, e2e.SEQUENCES
#: The restart test needs stream after the restart (a restart takes several seconds on a
#: loaded machine, twice as much bag time): five more recordings, about 60 s in all.
LONG_SEQUENCES = SEQUENCES + ('a12_s02_e03', 'a13_s02_e02', 'a14_s02_e02', 'a16_s02_e02',
                              'a16_s02_e03')
#: Replay speed of the restart test: real time, so a restart slowed down by a loaded
#: machine still leaves recordings after it (bag time passes no faster than wall time).
RESTART_RATE = 1.0


@pytest.fixture(scope='module')
def kard(datasets):
    from mhstp_ros.io.datasets import load_dataset
    return load_dataset(f'kard:{datasets / "KARD"}')


def _bag_and_reference(kard, kard_stage_model, tmp_path_factory, sequences):
    rec, path, _ = kard_stage_model
    bag = e2e.write_azure_bag(kard, sequences, tmp_path_factory.mktemp('e2e') / 'azure_bag',
                              gap_s=GAP_S)
    frames = e2e.graph_frames(bag)
    assert {f.body for f in frames} == {0}
    actions = e2e.reference_actions(rec, frames, DANGER)
    return bag, rec, path, frames, actions


@pytest.fixture(scope='module')
def short_bag(kard, kard_stage_model, tmp_path_factory):
    return _bag_and_reference(kard, kard_stage_model, tmp_path_factory, SEQUENCES)


@pytest.fixture(scope='module')
def long_bag(kard, kard_stage_model, tmp_path_factory):
    return _bag_and_reference(kard, kard_stage_model, tmp_path_factory, LONG_SEQUENCES)


def _graph(model_path, *, composed: bool) -> list[subprocess.Popen]:
    params = e2e.graph_params(model_path, DANGER)
    modules = ('pipeline',) if composed else e2e.STAGE_MODULES
    return [e2e.start(e2e.node_argv(m, params)) for m in modules]


def _replay_to_the_end(bag, collector_out, n_actions: int, procs, rate: float) -> list[dict]:
    """Replay ``bag`` at ``rate``; wait for its exit and ``n_actions`` actions; the records."""
    replay = e2e.start(e2e.replay_argv(bag, rate))
    procs.append(replay)
    out, _ = replay.communicate(timeout=180)
    assert replay.returncode == 0, out
    # the last action is decided when the features node's body timeout forgets the body
    e2e.wait_records(collector_out, lambda r: len(e2e.of_topic(r, 'actions')) >= n_actions,
                     60)
    time.sleep(1.0)                               # nothing more may arrive
    return e2e.read_records(collector_out)


@pytest.mark.parametrize('composed', [False, True], ids=['separate', 'composed'])
def test_azure_bag_through_the_graph_gives_the_core_decisions(short_bag, tmp_path, composed):
    """Every action equals the pure core's (labels, stamps, stage, reason) and every danger
    action yields exactly one alert with its content."""
    bag, rec, model_path, frames, reference = short_bag
    assert len(reference) >= 4
    assert {a['label'] for a in reference if a['danger']} >= set(DANGER)
    t0 = time.monotonic()
    out_file = tmp_path / 'collected.jsonl'
    collector = e2e.start(e2e.collector_argv(out_file))
    procs = [*_graph(model_path, composed=composed), collector]
    try:
        e2e.wait_ready(collector, 120)
        records = _replay_to_the_end(bag, out_file, len(reference), procs,
                                     e2e.COMPOSED_RATE if composed else RATE)
        outs = e2e.stop_all(procs)
    finally:
        e2e.kill_all(procs)
    actions = e2e.of_topic(records, 'actions')
    alerts = e2e.of_topic(records, 'alerts')
    assert not (failed := e2e.exit_failures(procs, outs)), failed
    lost = e2e.lost_windows(e2e.reference_windows(rec, frames), records)
    assert [e2e.key(a) for a in actions] == [e2e.key(a) for a in reference], \
        f'{len(lost)} windows never reached labelled_mhstp: {lost[:10]}; the bag has ' \
        f'{e2e.n_messages(bag)} skeleton messages; {e2e.last_diagnostics(records)}'
    assert actions == reference                   # the whole JSON, confidences included
    assert e2e.raised_alerts(alerts) == e2e.expected_alerts(reference, DANGER)
    print(f'{"composed" if composed else "separate"}: {len(actions)} actions, '
          f'{len(alerts)} alerts in {time.monotonic() - t0:.1f} s')


def test_a_killed_segmenter_restarts_and_the_test_states_what_is_lost(long_bag, tmp_path):
    """SIGKILL the segmenter mid-action and start it again: what an integrator loses.

    What is lost, exactly: the ``short_mhstp`` windows the features node publishes while the
    segmenter is down and until the restarted one is matched again (the topics are volatile:
    nothing is replayed to a late subscriber). The classifier keeps its state, so:

    * every action decided before the kill is published as without the kill;
    * the action in progress at the kill is decided on the windows that arrived before the
      lost block (the classifier sees the gap in the window numbers: reason ``gap``, decided
      at the last window that arrived, alerted if decided as a danger class); an action
      that starts in the gap is seen from the restart on; their labels and stamps can
      differ from the reference, and so can their alerts;
    * from the first stretch of ``confirm_windows + context`` neutral windows after the
      restart (the classifier's run state and stage-2 context are then the same as without
      the kill) every action is published exactly as without the kill and alerted once if
      it is a danger class;
    * nothing is published twice, and every alert is one published danger action.
    """
    from mhstp_ros.online.feeds import SegmentFeed

    bag, rec, model_path, frames, reference = long_bag
    windows = e2e.reference_windows(rec, frames)
    tracker = SegmentFeed(rec).tracker
    # kill inside the second action, in a non-neutral window
    second = reference[1]
    moving = [w for w in windows if not w.neutral
              and second['t_start'] < w.t_end < second['t_end']]
    t_kill = moving[len(moving) // 2].t_end

    t0 = time.monotonic()
    out_file = tmp_path / 'collected.jsonl'
    collector = e2e.start(e2e.collector_argv(out_file))
    params = e2e.graph_params(model_path, DANGER)
    procs = [*_graph(model_path, composed=False), collector]
    seg_index = e2e.STAGE_MODULES.index('segmenter_node')
    try:
        e2e.wait_ready(collector, 120)
        replay = e2e.start(e2e.replay_argv(bag, RESTART_RATE))
        procs.append(replay)
        seen = e2e.wait_records(out_file, lambda r: any(
            x['t'] >= t_kill for x in e2e.of_topic(r, 'labelled_mhstp')), 60)
        assert any(x['t'] >= t_kill for x in e2e.of_topic(seen, 'labelled_mhstp'))
        killed = procs[seg_index]
        killed.send_signal(signal.SIGKILL)
        killed.communicate(timeout=20)
        assert killed.returncode == -signal.SIGKILL
        procs[seg_index] = e2e.start(e2e.node_argv('segmenter_node', params))
        procs.append(killed)                      # reaped already; kept for the report
        out, _ = replay.communicate(timeout=180)
        assert replay.returncode == 0, out
        # the reference's last action comes after the restart: it must be published
        last = e2e.key(reference[-1])
        e2e.wait_records(out_file, lambda r: any(
            e2e.key(a) == last for a in e2e.of_topic(r, 'actions')), 60)
        time.sleep(1.0)                           # nothing more may arrive
        # the classifier's input count once it has had everything (a status after the last
        # action): the restarted segmenter matches it and the collector independently
        t_last = max(r['wall'] for r in e2e.read_records(out_file) if r['topic'] == 'actions')
        records = e2e.wait_records(out_file, lambda r: any(
            d['topic'] == 'diagnostics' and d['wall'] > t_last
            and d['data']['name'] == '/action_classifier' for d in r), 10)
        outs = e2e.stop_all(procs)
    finally:
        e2e.kill_all(procs)
    assert all(p.returncode == 0 for p in procs if p is not killed), outs

    # the windows that never reached labelled_mhstp: one block, the down time
    missing = e2e.lost_windows(windows, records)
    assert missing, 'no window was lost: the kill came too late or too early'
    assert missing == list(range(missing[0], missing[-1] + 1)), \
        f'windows lost outside one block: {missing}'
    # the classifier may have missed a few more windows than the collector: after the
    # block, as it matched the restarted segmenter later (and one at the kill)
    inputs = e2e.last_values(records)
    classifier_missed = (int(inputs['/mhstp_features']['total_outputs'])
                         - int(inputs['/action_classifier']['total_inputs']))
    skew = max(0, classifier_missed - len(missing)) + 1
    first, last = max(0, missing[0] - 1), min(len(windows) - 1, missing[-1] + skew)
    t_down, t_back = windows[first].t_end, windows[last].t_end
    need = tracker.confirm_windows + tracker.context
    run, sync = 0, None
    for w in windows[last + 1:]:
        run = run + 1 if w.neutral else 0
        if run >= need:
            sync = w.t_end
            break
    assert sync is not None, 'the bag ends before the graph can be back in step'
    before = [a for a in reference if a['t_decided'] < t_down]
    after = [a for a in reference if a['t_start'] > sync]
    affected = [a for a in reference if a not in before and a not in after]

    actions = e2e.of_topic(records, 'actions')
    alerts = e2e.of_topic(records, 'alerts')
    keys = [e2e.key(a) for a in actions]
    assert len(set(keys)) == len(keys), 'an action was published twice'
    for a in before + after:
        assert keys.count(e2e.key(a)) == 1, (
            f'reference action {e2e.key(a)} not published once; lost windows '
            f'{missing[0]}..{missing[-1]} (t_down {t_down}, in step at {sync}); published '
            f'{keys}; {e2e.last_diagnostics(records)}')
        assert a in actions                       # with its confidences
    assert after, 'no action after the restart: the graph did not recover'
    extra = [a for a in actions if a not in reference]
    for a in extra:                               # what the gap produced instead
        assert a['t_decided'] >= t_down and a['t_start'] <= sync, a
    # one alert per published danger action
    assert e2e.raised_alerts(alerts) == e2e.expected_alerts(actions, DANGER)
    assert set(e2e.expected_alerts(before + after, DANGER)) <= set(e2e.raised_alerts(alerts))
    print(f'restart: windows {missing[0]}..{missing[-1]} of {len(windows)} lost '
          f'(the classifier missed {classifier_missed}) '
          f'(stream {windows[missing[0]].t_end:.2f}..{windows[missing[-1]].t_end:.2f} s); '
          f'classifier back by {t_back:.2f} s, in step at {sync:.2f} s; reference actions '
          f'lost or changed: {[_span(a) for a in affected if a not in actions]}, unchanged '
          f'though near the gap: {[_span(a) for a in affected if a in actions]}; published '
          f'instead: {[_span(a) for a in extra]}; '
          f'{len(before)} before and {len(after)} after unchanged; '
          f'{time.monotonic() - t0:.1f} s')


def _span(action: dict) -> str:
    return f'{action["label"]} {action["t_start"]:.2f}..{action["t_end"]:.2f} s'
