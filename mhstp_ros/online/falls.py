"""Fall detection without training data: a kinematic rule on the canonical skeleton.

No dataset here has a fall class, and a care robot cannot wait for a trained model to see
one, so falls are recognised from the skeleton's geometry, relative to the person's own
size and the floor under their feet (internal frame, ``z`` up, metres):

* **length** ``L``: head to neck to pelvis plus one leg (hip, knee, ankle or foot), the
  median over the body's recent frames; about the standing height above the floor, and it
  does not change with the posture, so it is known before anything happens;
* **floor**: a low quantile of the lowest foot (or ankle) height over the recent frames
  (feet stay on the floor through sitting, bending and falling);
* **head height** ``h`` and **pelvis height** ``p`` above the floor, divided by ``L`` (about 1
  and 0.6 standing, 0.6-0.75 and 0.3-0.4 on a chair, under 0.3 and 0.2 lying);
* **descent speed**: how fast the head goes down, in ``L`` per second, over the last
  :attr:`FallConfig.speed_window_s`.

Three ways a fall is reported (:class:`FallEvent.kind`):

* ``impact``: the person goes *down* (``h < down_head`` and ``p < down_pelvis``) within
  ``descent_s`` of the head being *up* (``h >= up_head``), the head going down at least
  ``min_speed`` on the way, and stays down for ``confirm_s`` (at least ``confirm_share`` of
  those frames): the alert goes out ``confirm_s`` after the impact. Sitting, bending, picking
  something up and squatting are slower or do not bring head and pelvis down together, and
  come back up;
* ``down``: lying near the floor (``h < lying_head``, torso at least ``lying_tilt_deg`` from
  vertical) for ``down_s`` without such a fast descent: a slow slide from a chair, or a fall
  the sensor saw only in part. Lying down on the floor on purpose is reported too;
* ``lost``: tracking of the body ends while it was down or going down fast (a person who
  falls behind furniture or out of the sensor's view).

After an alert the body must be up again for ``rearm_s`` before it can raise another. A
frame whose feet are far below the floor (``below_floor``) is a tracking error (a whole
skeleton jumping down, as real trackers do) and is skipped: in a real fall the feet stay on
the floor.
The rule assumes a roughly level sensor (the skeleton adapter's plausibility check warns
when the body's up direction is off ``+z``) and needs a foot or ankle: a body whose legs
were never seen is not judged (:attr:`FallDetector.judged`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields

import numpy as np

from mhstp_ros.core.skeleton import JOINT_INDEX
from mhstp_ros.errors import ConfigError

__all__ = ['FALL_KINDS', 'FallConfig', 'FallDetector', 'FallEvent', 'Posture', 'detect_falls',
           'posture']

#: How a fall was recognised (see the module docstring).
FALL_KINDS: tuple[str, ...] = ('impact', 'down', 'lost')

_J = JOINT_INDEX
_HEAD, _NECK, _SPINE, _HC = _J['head'], _J['shoulder_center'], _J['spine'], _J['hip_center']
_HIPS = (_J['hip_left'], _J['hip_right'])
_KNEES = (_J['knee_left'], _J['knee_right'])
_ANKLES = (_J['ankle_left'], _J['ankle_right'])
_FEET = (_J['foot_left'], _J['foot_right'])


@dataclass(frozen=True)
class FallConfig:
    """Thresholds of the fall rule (heights in body lengths ``L``, times in seconds).

    Attributes:
        up_head: head height of a person who is up (standing or walking).
        down_head, down_pelvis: head and pelvis heights below which the person is down.
        min_speed: smallest peak descent speed of the head of an ``impact`` (L/s); a fall
            reaches 2-3, sitting down and bending stay near 1 or below.
        speed_window_s: time over which the descent speed is measured.
        descent_s: longest time from up to down of an ``impact``.
        confirm_s, confirm_share: an impact is confirmed when the person stays down for
            ``confirm_s`` in at least this share of the frames.
        lying_head, lying_tilt_deg, down_s: lying near the floor for ``down_s`` is a
            ``down`` fall.
        rearm_s: time up after an alert before the body can raise another.
        history_s: frames kept per body for the floor and length estimates.
        floor_quantile: quantile of the lowest foot height that is the floor.
        refresh_s: how often the floor and length estimates are recomputed.
        below_floor: a frame whose lowest foot is more than this far below the floor (L)
            is a tracking error (a whole skeleton jumping down), not a fall: it is skipped.
    """

    up_head: float = 0.75
    down_head: float = 0.45
    down_pelvis: float = 0.3
    min_speed: float = 1.3
    speed_window_s: float = 0.1
    descent_s: float = 1.5
    confirm_s: float = 0.5
    confirm_share: float = 0.6
    lying_head: float = 0.3
    lying_tilt_deg: float = 60.0
    down_s: float = 4.0
    rearm_s: float = 1.0
    history_s: float = 10.0
    floor_quantile: float = 0.1
    refresh_s: float = 0.25
    below_floor: float = 0.15

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f'fall rule: {f.name} must be a positive number, '
                                  f'got {value!r}')
        if not self.down_head < self.up_head:
            raise ConfigError(f'fall rule: down_head ({self.down_head}) must be below up_head '
                              f'({self.up_head})')
        for name in ('confirm_share', 'floor_quantile'):
            if getattr(self, name) > 1:
                raise ConfigError(f'fall rule: {name} must be at most 1, '
                                  f'got {getattr(self, name)}')


@dataclass(frozen=True)
class FallEvent:
    """One detected fall of one body.

    Attributes:
        body: body id.
        kind: one of :data:`FALL_KINDS`.
        t_start: when the person was last up before the fall (``impact``, ``lost``) or
            began lying (``down``), s.
        t_impact: first frame down (``impact``, ``down``) or the last frame seen (``lost``).
        t_detected: the frame at which the rule fired (the alert's time).
        peak_speed: fastest head descent before it (L/s).
        head, pelvis: head and pelvis height at ``t_detected`` (L).
    """

    body: int
    kind: str
    t_start: float
    t_impact: float
    t_detected: float
    peak_speed: float
    head: float
    pelvis: float


@dataclass(frozen=True)
class Posture:
    """Per-frame quantities of the rule, each (F,) (``NaN`` where a joint is missing).

    Attributes:
        head_z, pelvis_z: heights (m) of the head (or neck) and the pelvis.
        feet_z: height of the lowest foot or ankle (m).
        length: head-neck-pelvis plus leg length (m).
        tilt_deg: angle of the torso (pelvis to neck) from vertical.
    """

    head_z: np.ndarray
    pelvis_z: np.ndarray
    feet_z: np.ndarray
    length: np.ndarray
    tilt_deg: np.ndarray


def _first_present(*candidates: np.ndarray) -> np.ndarray:
    out = candidates[0].copy()
    for alt in candidates[1:]:
        missing = ~np.isfinite(out).all(axis=-1)
        out[missing] = alt[missing]
    return out


def _norm(v: np.ndarray) -> np.ndarray:
    return np.linalg.norm(v, axis=-1)


def posture(positions: np.ndarray) -> Posture:
    """The rule's quantities of frames ``positions`` (F, 20, 3) or one frame (20, 3)."""
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim == 2:
        pos = pos[None]
    if pos.ndim != 3 or pos.shape[1:] != (20, 3):
        raise ConfigError(f'posture needs (F, 20, 3) positions, got {pos.shape}')
    hips = pos[:, list(_HIPS)]
    pelvis = _first_present(pos[:, _HC], hips.mean(axis=1), pos[:, _SPINE])
    neck = _first_present(pos[:, _NECK], pos[:, _SPINE])
    head = _first_present(pos[:, _HEAD], neck)
    lows = pos[:, [*_FEET, *_ANKLES], 2]
    with np.errstate(invalid='ignore'):
        feet_z = np.where(np.isfinite(lows).any(axis=1),
                          np.nanmin(np.where(np.isfinite(lows), lows, np.inf), axis=1), np.nan)
        legs = []
        for side in range(2):
            lower = _first_present(pos[:, _ANKLES[side]], pos[:, _FEET[side]])
            legs.append(_norm(pos[:, _KNEES[side]] - pos[:, _HIPS[side]])
                        + _norm(lower - pos[:, _KNEES[side]]))
        leg = np.fmax(legs[0], legs[1])
        length = _norm(head - neck) + _norm(neck - pelvis) + leg
        torso = neck - pelvis
        cos = torso[:, 2] / _norm(torso)
        tilt = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return Posture(head[:, 2], pelvis[:, 2], feet_z, length, tilt)


@dataclass
class _Body:
    """Recent history and rule state of one body."""

    times: deque = field(default_factory=deque)
    feet: deque = field(default_factory=deque)
    lengths: deque = field(default_factory=deque)
    heads: deque = field(default_factory=deque)       # (t, head height in L)
    t_up: float = -math.inf                           # last frame up
    peak: float = 0.0                                 # fastest descent since t_up
    candidate: float | None = None                    # first frame down of a possible impact
    confirm: list = field(default_factory=list)       # down flags since the candidate
    lying_since: float | None = None
    alerted: bool = False                             # waiting to be up for rearm_s
    up_since: float | None = None
    last: tuple = ()                                  # (t, head, pelvis, down, speed)
    floor: float | None = None                        # floor height (m)
    length: float | None = None                       # body length L (m)
    t_estimated: float = -math.inf                    # when floor and length were computed


class FallDetector:
    """Streaming fall rule over many bodies (pure; the ``danger_alert`` node feeds it).

    :meth:`push` one frame of one body at a time (times in seconds, increasing per body);
    :meth:`forget` when the tracker loses the body. Both return the falls they detect.
    """

    def __init__(self, config: FallConfig | None = None) -> None:
        self.config = config or FallConfig()
        self._bodies: dict[int, _Body] = {}
        #: frames skipped because the feet were far below the floor (tracking errors)
        self.n_implausible = 0

    def judged(self, body: int) -> bool:
        """Whether ``body`` has the floor and length estimates the rule needs."""
        b = self._bodies.get(body)
        return bool(b and b.floor is not None and b.length is not None)

    def push(self, body: int, t: float, positions: np.ndarray) -> list[FallEvent]:
        """One frame (20, 3) of ``body`` at time ``t`` (s); the falls it completes."""
        return self.push_frame(t, {body: positions})

    def push_frame(self, t: float, bodies: dict[int, np.ndarray]) -> list[FallEvent]:
        """One frame of several bodies ``{body: (20, 3)}`` at ``t`` (s): one posture pass."""
        if not bodies:
            return []
        ids = list(bodies)
        pst = posture(np.stack([np.asarray(bodies[b], dtype=np.float64) for b in ids]))
        out: list[FallEvent] = []
        for k, body in enumerate(ids):
            out += self.push_posture(body, t, pst, k)
        return out

    def push_posture(self, body: int, t: float, pst: Posture, k: int = 0) -> list[FallEvent]:
        """Frame ``k`` of precomputed :func:`posture` arrays as ``body``'s frame at ``t``."""
        c = self.config
        t = float(t)
        b = self._bodies.setdefault(int(body), _Body())
        if b.times and t <= b.times[-1]:
            return []
        self._remember(b, t, float(pst.feet_z[k]), float(pst.length[k]))
        head_z = float(pst.head_z[k])
        if b.floor is None or b.length is None or not math.isfinite(head_z):
            return []
        head = (head_z - b.floor) / b.length
        pelvis = (float(pst.pelvis_z[k]) - b.floor) / b.length
        feet = (float(pst.feet_z[k]) - b.floor) / b.length
        if feet < -c.below_floor:   # the body sank through the floor: a tracking error
            self.n_implausible += 1
            return []
        tilt = float(pst.tilt_deg[k])
        b.heads.append((t, head))
        while b.heads[0][0] < t - c.speed_window_s - 1.0:
            b.heads.popleft()
        speed = self._speed(b, t, head)
        down = head < c.down_head and (not math.isfinite(pelvis) or pelvis < c.down_pelvis)
        lying = head < c.lying_head and (not math.isfinite(tilt) or tilt >= c.lying_tilt_deg)
        b.last = (t, head, pelvis, down, speed)
        return self._step(int(body), b, t, head, pelvis, speed, down, lying)

    def forget(self, body: int, t: float | None = None) -> list[FallEvent]:
        """``body`` is no longer tracked; a ``lost`` fall when it was down or going down."""
        b = self._bodies.pop(int(body), None)
        if b is None or not b.last or b.alerted:
            return []
        c = self.config
        t_last, head, pelvis, down, _ = b.last
        going_down = b.peak >= c.min_speed and t_last - b.t_up <= c.descent_s
        if not (down or b.candidate is not None or going_down):
            return []
        return [FallEvent(int(body), 'lost', _finite(b.t_up, t_last), t_last,
                          t_last if t is None else float(t), b.peak, head, pelvis)]

    def reset(self) -> None:
        """Forget every body without reporting anything."""
        self._bodies.clear()

    def _remember(self, b: _Body, t: float, feet: float, length: float) -> None:
        """Add a frame to the history; refresh the floor and length every ``refresh_s``."""
        c = self.config
        b.times.append(t)
        if math.isfinite(feet):
            b.feet.append(feet)
        if math.isfinite(length):
            b.lengths.append(length)
        while b.times[0] < t - c.history_s:
            b.times.popleft()
        for q in (b.feet, b.lengths):
            while len(q) > len(b.times):
                q.popleft()
        if b.floor is None or t - b.t_estimated >= c.refresh_s:
            if b.feet:
                b.floor = float(np.quantile(np.fromiter(b.feet, float), c.floor_quantile))
            if b.lengths:
                length = float(np.median(np.fromiter(b.lengths, float)))
                b.length = length if length > 0 else None
            b.t_estimated = t

    def _speed(self, b: _Body, t: float, head: float) -> float:
        """Descent speed of the head (L/s) over the last ``speed_window_s``."""
        window = self.config.speed_window_s
        for t0, h0 in reversed(b.heads):
            if t - t0 >= window:
                return (h0 - head) / (t - t0)
        return 0.0

    def _step(self, body: int, b: _Body, t: float, head: float, pelvis: float, speed: float,
              down: bool, lying: bool) -> list[FallEvent]:
        c = self.config
        if head >= c.up_head:
            b.t_up, b.peak, b.candidate, b.lying_since = t, 0.0, None, None
            b.up_since = t if b.up_since is None else b.up_since
            if b.alerted and t - b.up_since >= c.rearm_s:
                b.alerted = False
            return []
        b.up_since = None
        b.peak = max(b.peak, speed)
        b.lying_since = (b.lying_since if b.lying_since is not None else t) if lying else None
        if b.alerted:
            return []
        if b.candidate is None and down and b.peak >= c.min_speed \
                and t - b.t_up <= c.descent_s:
            b.candidate, b.confirm = t, []
        if b.candidate is not None:
            b.confirm.append(down)
            if t - b.candidate >= c.confirm_s:
                start, b.candidate = b.candidate, None
                if np.mean(b.confirm) >= c.confirm_share:
                    b.alerted = True
                    return [FallEvent(body, 'impact', _finite(b.t_up, start), start, t,
                                      b.peak, head, pelvis)]
        if b.lying_since is not None and t - b.lying_since >= c.down_s:
            b.alerted = True
            return [FallEvent(body, 'down', b.lying_since, b.lying_since, t, b.peak, head,
                              pelvis)]
        return []


def _finite(value: float, fallback: float) -> float:
    return value if math.isfinite(value) else fallback


def detect_falls(times: np.ndarray, positions: np.ndarray, config: FallConfig | None = None,
                 *, body: int = 0, lost_at_end: bool = False) -> list[FallEvent]:
    """Falls in one body's frames ``positions`` (F, 20, 3) at ``times`` (F,) s.

    ``lost_at_end``: the recording ends because tracking was lost (a stream), not because
    a clip was cut, so a body down at the end is a ``lost`` fall.
    """
    det = FallDetector(config)
    pst = posture(positions)
    out: list[FallEvent] = []
    for k, t in enumerate(np.asarray(times, dtype=np.float64)):
        out += det.push_posture(body, float(t), pst, k)
    if lost_at_end and len(times):
        out += det.forget(body, float(times[-1]))
    return out
