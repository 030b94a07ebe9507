"""The command line's display of an online model's training phases.

:func:`training_progress` builds the :data:`~mhstp_ros.online.progress.ProgressCallback` the
training verbs pass to :meth:`OnlineRecognizer.fit
<mhstp_ros.online.recognizer.OnlineRecognizer.fit>`: a tqdm bar per phase on stderr when it
is a terminal (never with ``--quiet``), and optionally one line per finished phase with its
wall time, printed whatever the output is (the demo's log).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TextIO

from tqdm import tqdm

__all__ = ['training_progress']


def training_progress(*, quiet: bool = False, say: Callable[[str], None] | None = None,
                      prefix: str = '', stream: TextIO | None = None,
                      bars: bool | None = None) -> Callable[[str, int, int, float], None] | None:
    """A progress callback for :meth:`OnlineRecognizer.fit`, or ``None`` if it shows nothing.

    Args:
        quiet: no bars and no lines.
        say: if given, called with one line per finished phase (``'features: 12.3 s'``).
        prefix: put before each bar's phase name (e.g. the split being trained).
        stream: where the bars go (default: stderr).
        bars: force the bars on or off (default: only when ``stream`` is a terminal).
    """
    if quiet:
        return None
    out = sys.stderr if stream is None else stream
    show_bars = bool(getattr(out, 'isatty', lambda: False)()) if bars is None else bars
    if not show_bars and say is None:
        return None
    state: dict[str, tqdm] = {}

    def progress(phase: str, done: int, total: int, seconds: float) -> None:
        bar = state.get(phase)
        if show_bars and bar is None and total > 0:
            bar = state[phase] = tqdm(total=total, desc=f'{prefix}{phase}', unit='step',
                                      file=out, leave=False, dynamic_ncols=True)
        if bar is not None:
            bar.n = done
            bar.refresh()
        if done >= total:
            if bar is not None:
                bar.close()
                del state[phase]
            if say is not None:
                say(f'{prefix}{phase}: {seconds:.1f} s' if total else
                    f'{prefix}{phase}: skipped')

    return progress
