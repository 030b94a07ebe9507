"""Early warning on continuous streams: how much sooner a danger action alerts, at what cost.

Each stream is replayed frame by frame once through a session with the early warning off.
After every window that grows a body's open run (from the session's ``min_run_windows`` on)
the leading class of each scorer is recorded (:meth:`EarlyWarning.leader
<mhstp_ros.online.early_warning.EarlyWarning.leader>`), and every final decision is kept.
The provisional decision of a setting (scorer, threshold, first check, period) is then the
first recorded check of a run that is due under it and whose leader is a danger class with
at least that probability: what :meth:`EarlyWarning.check
<mhstp_ros.online.early_warning.EarlyWarning.check>` does live, so one replay serves every
setting of a sweep.

Per true danger instance (label, clip start, clip end) of the streams: the end-of-action
alert is the final decision matched to it (:func:`~mhstp_ros.online.streams.match_decisions`);
the early one the first provisional decision of its label whose run overlaps it. Times
are from the clip's first frame (the clip's own rest included, the same for both). A
provisional decision that matches no instance of its label is a false suspected alert; one
whose run's final label differs is withdrawn.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from mhstp_ros.online.decision import Decision
from mhstp_ros.online.early_warning import SCORERS, EarlySettings, EarlyWarning, both_leader
from mhstp_ros.online.recognizer import OnlineRecognizer
from mhstp_ros.online.streams import Stream, match_decisions

__all__ = ['Check', 'EarlyOutcome', 'Replay', 'THRESHOLDS', 'outcome', 'replay_stream']

#: Thresholds of the sweep.
THRESHOLDS: tuple[float, ...] = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98)


@dataclass(frozen=True)
class Check:
    """One scored window of an open run: run start, check time, windows, leader per scorer."""

    body: int
    run_start: float
    t: float
    t_end: float
    n_windows: int
    leaders: dict[str, tuple[str, float]]


@dataclass
class Replay:
    """One stream's final decisions, open-run checks, truth and duration (s)."""

    decisions: list[Decision]
    checks: list[Check]
    truth: list[tuple[str, float, float]]
    seconds: float
    check_ms: dict[str, list[float]] = field(default_factory=dict)


#: The scorers a replay records (``both`` is composed from them, :func:`leader_of`).
RECORDED: tuple[str, ...] = ('stage2', 'stage1')


def leader_of(check: Check, scorer: str) -> tuple[str, float]:
    """A recorded check's ``(label, probability)`` under ``scorer``."""
    if scorer == 'both':
        return both_leader(check.leaders['stage1'], check.leaders['stage2'])
    return check.leaders[scorer]


def replay_stream(rec: OnlineRecognizer, stream: Stream,
                  scorers: Sequence[str] = RECORDED) -> Replay:
    """Replay ``stream`` (one body) recording every open-run check of every scorer."""
    import time

    session = rec.new_session()
    min_run = session.min_run_windows
    warn = {s: EarlyWarning(rec, EarlySettings(scorer=s, min_windows=1, every=1),
                            min_run_windows=min_run) for s in scorers}
    decisions: list[Decision] = []
    checks: list[Check] = []
    ms: dict[str, list[float]] = {s: [] for s in scorers}
    last_n = -1
    seq = stream.sequence
    for t, p in zip(seq.times, seq.positions, strict=True):
        try:
            decisions += session.push(0, float(t), p)
        except ValueError:
            continue
        run = session.tracker.open_run(0)
        n = -1 if run is None else len(run.vecs)
        if run is not None and n != last_n and n >= min_run:
            leaders = {}
            for s, w in warn.items():
                t0 = time.perf_counter()
                label, conf, _ = w.leader(run)
                ms[s].append((time.perf_counter() - t0) * 1e3)
                leaders[s] = (label, conf)
            checks.append(Check(0, float(run.t_start), float(t), float(run.t_end), n, leaders))
        last_n = n
    decisions += session.flush(float(seq.times[-1]))
    return Replay(decisions, checks, list(stream.truth),
                  float(seq.times[-1] - seq.times[0]), ms)


def provisional(checks: Iterable[Check], settings: EarlySettings, danger: frozenset[str],
                min_run_windows: int) -> list[Check]:
    """The checks that raise a provisional decision under ``settings`` (one per run)."""
    first = max(settings.min_windows, min_run_windows)
    out, done = [], set()
    streak: tuple[float, str, int] = (math.nan, '', 0)    # run, leader, consecutive checks
    for c in checks:
        if c.run_start in done or c.n_windows < first or \
                (c.n_windows - first) % settings.every:
            continue
        label, conf = leader_of(c, settings.scorer)
        if label not in danger or not conf >= settings.threshold:
            streak = (c.run_start, '', 0)
            continue
        same = streak[0] == c.run_start and streak[1] == label
        streak = (c.run_start, label, streak[2] + 1 if same else 1)
        if streak[2] >= settings.agree:
            done.add(c.run_start)
            out.append(c)
    return out


@dataclass
class EarlyOutcome:
    """Early against end-of-action alerts of danger classes over a set of streams."""

    settings: EarlySettings
    n_instances: int = 0
    early_hits: int = 0
    final_hits: int = 0
    final_delay: list[float] = field(default_factory=list)   # s from clip start, per hit
    first_delay: list[float] = field(default_factory=list)   # earliest alert, same instances
    gains: list[float] = field(default_factory=list)         # final minus early (both hit)
    n_suspected: int = 0
    false_suspected: int = 0
    false_final: int = 0
    withdrawn_true: int = 0      # right provisional label, final decision another
    withdrawn_false: int = 0     # wrong provisional label, withdrawn by the final decision
    unwithdrawn_false: int = 0   # wrong provisional label that the final decision repeats
    hours: float = 0.0

    def per_hour(self, n: int) -> float:
        """``n`` events per hour of stream."""
        return n / self.hours if self.hours > 0 else math.nan


def outcome(replays: Sequence[Replay], settings: EarlySettings, danger: Iterable[str],
            min_run_windows: int) -> EarlyOutcome:
    """Score ``settings`` on recorded replays (see the module docstring)."""
    danger = frozenset(danger)
    res = EarlyOutcome(settings)
    for rp in replays:
        res.hours += rp.seconds / 3600.0
        final = {d.t_start: d for d in rp.decisions}
        alerts = [d for d in rp.decisions if d.label in danger]
        truth = [(i, t) for i, t in enumerate(rp.truth) if t[0] in danger]
        matches, false_pos, _ = match_decisions(alerts, [t for _, t in truth])
        res.false_final += len(false_pos)
        final_at = {truth[j][0]: alerts[i].t_decided for i, j, _ in matches}
        early = provisional(rp.checks, settings, danger, min_run_windows)
        res.n_suspected += len(early)
        used: set[int] = set()
        early_at: dict[int, float] = {}
        for c in early:
            label = leader_of(c, settings.scorer)[0]
            hit = next((i for i, (lab, a, b) in truth if lab == label and i not in used
                        and min(b, c.t_end) - max(a, c.run_start) >= 0), None)
            d = final.get(c.run_start)
            same = d is not None and d.label == label
            if hit is None:
                res.false_suspected += 1
                res.withdrawn_false += not same
                res.unwithdrawn_false += same
            else:
                used.add(hit)
                early_at[hit] = c.t
                res.withdrawn_true += not same
        for i, (_, a, _) in truth:
            res.n_instances += 1
            res.early_hits += i in early_at
            if i in final_at:
                res.final_hits += 1
                res.final_delay.append(final_at[i] - a)
                first = min(final_at[i], early_at.get(i, math.inf))
                res.first_delay.append(first - a)
                if i in early_at:
                    res.gains.append(final_at[i] - early_at[i])
    return res


def _q(values: Sequence[float], q: float) -> str:
    return f'{np.percentile(values, q):.2f}' if len(values) else '-'


def format_outcome(res: EarlyOutcome) -> str:
    """One line of a sweep."""
    s = res.settings
    return (f'{s.scorer:6s} {s.threshold:5.2f} {s.min_windows:3d} {s.every:3d} {s.agree:3d} | '
            f'{res.early_hits:3d}/{res.n_instances:<3d} {res.final_hits:3d}/{res.n_instances:<3d} '
            f'| {_q(res.final_delay, 50):>5s} {_q(res.first_delay, 50):>5s} '
            f'{_q(res.gains, 50):>5s} {_q(res.gains, 5):>5s} | '
            f'{res.n_suspected:4d} {res.false_suspected:4d} '
            f'{res.per_hour(res.false_suspected):7.1f} {res.per_hour(res.false_final):7.1f} | '
            f'{res.withdrawn_false:4d} {res.unwithdrawn_false:4d} {res.withdrawn_true:4d}')


SWEEP_HEADER = ('scorer thresh min  k agr | early     final   | final first  gain  gain | '
                'susp fals false/h final/h | wdr- kept wdr+\n'
                '                         | hits      hits    |  p50   p50   p50   p05 | '
                '                 susp   alerts  |')


def candidates(min_run_windows: int) -> list[EarlySettings]:
    """The settings a sweep scores: both scorers, thresholds, first check, period, agreement."""
    out = []
    for scorer in SCORERS:
        for threshold in (0.5, 0.8, 0.9, 0.98):
            for first in sorted({int(min_run_windows), 6}):
                for every in (1, 2):
                    for agree in (1, 2, 3):
                        out.append(EarlySettings(scorer, threshold, first, every, agree))
    return out


def choose(outcomes: Sequence[EarlyOutcome]) -> EarlyOutcome:
    """The setting to use, from a sweep on training subjects' streams.

    Rule: no more false suspected alerts per hour than the end-of-action alerts' false
    alerts on the same streams (an early warning is not wrong more often than today's
    alert), and among those the most danger instances suspected with the right label; ties
    go to the larger median gain, then to fewer false suspected alerts, then to the earlier
    candidate. When no setting qualifies, the one with the fewest false suspected alerts.
    """
    ok = [o for o in outcomes if o.false_suspected <= o.false_final]
    if not ok:
        return min(outcomes, key=lambda o: o.false_suspected)
    return max(ok, key=lambda o: (o.early_hits,
                                  float(np.median(o.gains)) if o.gains else -math.inf,
                                  -o.false_suspected))
