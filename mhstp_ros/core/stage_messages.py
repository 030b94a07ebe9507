"""What the stages of the online pipeline hand one another, as plain data (no ROS).

The features stage turns frames into :class:`WindowMessage` objects (one short window of one
body, or one body event); the segmentation stage reads them and reports the start and end
of each run as :class:`SegmentEvent` objects. The pure online core
(:mod:`mhstp_ros.online.feeds`) produces and consumes them; the message codec
(:mod:`mhstp_ros.msg_adapters.short_mhstp`) puts them on the wire (``short_mhstp``,
``labelled_mhstp``, ``segments``). They live in the core so both sides share one
definition without an upward import.
"""

from __future__ import annotations

from dataclasses import dataclass

from mhstp_ros.core.streaming import ShortWindow

__all__ = ['EVENTS', 'FLUSH', 'FORGET', 'GAP', 'KIND_NAMES', 'WINDOW', 'SegmentEvent',
           'WindowMessage']

#: A completed short window of one body.
WINDOW = 0
#: A tracking gap: the body's state was reset; its pending run is decided at ``t``.
GAP = 1
#: The body left (timeout on the receive clock): decide its pending run, drop its state.
FORGET = 2
#: Shutdown or end of stream: decide the body's pending run at ``t``.
FLUSH = 3
#: Kind number -> name (logs, diagnostics, error messages).
KIND_NAMES: dict[int, str] = {WINDOW: 'window', GAP: 'gap', FORGET: 'forget', FLUSH: 'flush'}
#: Values of :attr:`SegmentEvent.event`.
EVENTS: tuple[str, ...] = ('start', 'end')


@dataclass(frozen=True)
class WindowMessage:
    """One short window of one body, or one event of that body.

    Attributes:
        kind: :data:`WINDOW`, :data:`GAP`, :data:`FORGET` or :data:`FLUSH`.
        body: body id (>= 0).
        t: the window's ``t_end`` (kind window) or the event time (s, source clock: the
            body's last accepted frame for gap and forget).
        window: the :class:`~mhstp_ros.core.streaming.ShortWindow` (kind window only,
            else ``None``).
        neutral: the neutral SVM's verdict as 1.0 / 0.0 once the segmenter has labelled
            the window (``labelled_mhstp``); 0.0 before and for events.
    """

    kind: int
    body: int
    t: float
    window: ShortWindow | None = None
    neutral: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KIND_NAMES:
            raise ValueError(f'kind must be one of {sorted(KIND_NAMES)}, got {self.kind!r}')
        if (self.kind == WINDOW) != (self.window is not None):
            raise ValueError('a window message carries a window and an event message none '
                             f'(kind {KIND_NAMES[self.kind]})')

    @property
    def kind_name(self) -> str:
        """``'window'``, ``'gap'``, ``'forget'`` or ``'flush'``."""
        return KIND_NAMES[self.kind]


@dataclass(frozen=True)
class SegmentEvent:
    """The start or the end of one run of one body (for observers of the segmentation).

    Attributes:
        body: body id.
        event: ``'start'`` (the first non-neutral window) or ``'end'`` (the run ended).
        stamp: stream time of the event (s): the window's ``t_end`` that started the run,
            or the time the run was decided.
        t_start, t_end: span of the run's windows so far (s).
        reason: ``'motion'`` for a start (``'split'``: the rest of a split run, right
            after the end of its first part); for an end why the run ended (``neutral``,
            ``split``, ``max_run``, ``gap``, ``forget``, ``flush``), with ``+short`` when
            the run is shorter than ``min_run_windows``.
    """

    body: int
    event: str
    stamp: float
    t_start: float
    t_end: float
    reason: str

    def __post_init__(self) -> None:
        if self.event not in EVENTS:
            raise ValueError(f'event must be one of {EVENTS}, got {self.event!r}')

