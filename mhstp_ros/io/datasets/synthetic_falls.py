"""SYNTHETIC falls for the fall rule's tests and ``mhstp eval falls``.

No real dataset here has a fall class. Each scene is one body in the internal frame (``z``
up, metres, 30 Hz): a person of the synthetic scene
(:mod:`mhstp_ros.io.datasets.synthetic`) stands, then falls in one of several ways, then
lies still with tracker noise. The poses are rigid rotations of the standing (or seated)
skeleton about the feet, blended over the fall: bones shorten a little mid-fall, as a
tracker's do.
"""

from __future__ import annotations

import numpy as np

from mhstp_ros.core.skeleton import JOINT_INDEX
from mhstp_ros.errors import DataError
from mhstp_ros.io.datasets.synthetic import make_person, perform

__all__ = ['FPS', 'KINDS', 'fall_scene']

FPS = 30.0
#: Fall kinds: direction of the head's travel in the person's frame, fall duration (s).
KINDS: dict[str, tuple[tuple[float, float], float]] = {
    'backwards': ((1.0, 0.0), 0.8),     # away from the sensor (the person faces -x)
    'forwards': ((-1.0, 0.0), 0.8),
    'sideways': ((0.0, 1.0), 0.9),
    'collapse': ((1.0, 0.0), 0.7),      # legs give way: the body comes down in place
    'slide': ((-1.0, 0.0), 3.0),        # slow slide from a chair to the floor
}

_ANKLES = [JOINT_INDEX['ankle_left'], JOINT_INDEX['ankle_right']]
_PELVIS = JOINT_INDEX['hip_center']


def _rotate_about(pos: np.ndarray, pivot: np.ndarray, axis: np.ndarray,
                  angle: float) -> np.ndarray:
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                  [-axis[1], axis[0], 0.0]])
    r = np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)
    return (pos - pivot) @ r.T + pivot


def _lying(start: np.ndarray, direction: np.ndarray, in_place: bool) -> np.ndarray:
    """The ``start`` skeleton (20, 3) rotated 88 degrees about its feet towards ``direction``."""
    pivot = start[_ANKLES].mean(axis=0)
    axis = np.cross([0.0, 0.0, 1.0], direction)
    axis /= np.linalg.norm(axis)
    lying = _rotate_about(start, pivot, axis, np.radians(88.0))
    if in_place:   # the pelvis lands where the feet were
        shift = pivot - lying[_PELVIS]
        lying = lying + np.array([shift[0], shift[1], 0.0])
    return lying


def fall_scene(kind: str, *, seed: int = 0, stand_s: float = 2.0, lie_s: float = 40.0,
               noise_m: float = 0.01) -> tuple[np.ndarray, np.ndarray, float]:
    """``(times (F,), positions (F, 20, 3), t_floor)`` of one SYNTHETIC fall.

    ``t_floor``: when the body reaches the floor (the impact), s.
    """
    if kind not in KINDS:
        raise DataError(f'unknown synthetic fall {kind!r}: expected one of {", ".join(KINDS)}')
    rng = np.random.default_rng(seed)
    person = make_person(f'fall{seed}', rng)
    (dx, dy), duration = KINDS[kind]
    standing = perform(person, 'hand_clap', rng, noise_m=0.0).positions[0]
    direction = np.array([dx, dy, 0.0])
    end = _lying(standing, direction, in_place=kind in ('collapse', 'slide'))
    first = standing
    if kind == 'slide':   # from the seated pose of a sit-down, lying where the chair was
        first = perform(person, 'sit_down', rng, noise_m=0.0).positions[-1]
        shift = first[_PELVIS] - end[_PELVIS]
        end = end + np.array([shift[0], shift[1], 0.0])
    n_stand, n_fall, n_lie = (int(round(s * FPS)) for s in (stand_s, duration, lie_s))
    s = (np.arange(1, n_fall + 1) / n_fall)[:, None, None]
    if kind in ('collapse', 'slide'):
        profile = s if kind == 'slide' else s ** 2
        falling = first + profile * (end - first)
    else:   # rotation about the feet, accelerating as a falling body does
        pivot = first[_ANKLES].mean(axis=0)
        axis = np.cross([0.0, 0.0, 1.0], direction)
        axis /= np.linalg.norm(axis)
        falling = np.stack([_rotate_about(first, pivot, axis, np.radians(88.0) * float(a) ** 2)
                            for a in s[:, 0, 0]])
    positions = np.concatenate([np.repeat(first[None], n_stand, axis=0), falling,
                                np.repeat(end[None], n_lie, axis=0)])
    positions = positions + rng.normal(0.0, noise_m, size=positions.shape)
    times = np.arange(len(positions)) / FPS
    return times, positions, (n_stand + n_fall - 1) / FPS
