"""One module per ``mhstp`` verb, plus small helpers the verbs share."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from mhstp_ros.errors import ConfigError
from mhstp_ros.skeleton import Sample, natural_key


def select_samples(samples: Sequence[Sample], attr: str, values: Iterable[str] | None, *,
                   option: str, exclude: bool = False) -> list[Sample]:
    """Keep (or, with ``exclude``, drop) the samples whose ``attr`` is one of ``values``.

    ``None``/empty ``values`` keeps every sample. A value no sample has is a
    :class:`ConfigError` naming ``option`` and the values that exist, so a typo on the
    command line never silently selects nothing (or everything).
    """
    if not values:
        return list(samples)
    wanted = set(values)
    present = {getattr(s, attr) for s in samples}
    unknown = wanted - present
    if unknown:
        raise ConfigError(f'{option}: {sorted(unknown, key=natural_key)} not in the dataset '
                          f'(have: {", ".join(sorted(present, key=natural_key))})')
    return [s for s in samples if (getattr(s, attr) in wanted) != exclude]
