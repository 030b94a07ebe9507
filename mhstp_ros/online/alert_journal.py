"""The on-disk alert journal: JSON lines, one record per line, fsync'ed (pure, no ROS).

Every alert message ``danger_alert`` publishes is first appended here (``write``, flush,
``os.fsync``), so a restarted node knows every alert still open and the next sequence
number. The last version of each ``id`` wins.

Crash safety:

- A torn last line (the process was killed in the middle of a write: no final newline, or
  not JSON) is skipped with a warning and cut off the file, so the next record starts on a
  line of its own; every earlier record is kept.
- Any other line that cannot be read (not JSON, not an alert record) means the file is not
  what this code wrote: by default it is refused (:class:`JournalError` naming the file and
  line); with ``on_corrupt='rotate'`` it is renamed to ``<name>.corrupt-<UTC time>`` (kept,
  never emptied) and a new journal is started, with a warning naming both files.

One writer: the journal holds an exclusive lock on ``<name>.lock`` while it is open, so a
second ``danger_alert`` on the same journal is refused instead of interleaving records (the
operating system releases the lock when the process dies, kill -9 included).

Size: when the file holds more than ``max_records`` lines it is compacted: rewritten (a
temporary file, fsync, atomic rename) with a header line carrying the next sequence number
and the last version of every alert still open. Acknowledged, resolved and withdrawn alerts
are dropped then; open alerts are never dropped.
"""

from __future__ import annotations

import fcntl
import json
import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from mhstp_ros.errors import DataError
from mhstp_ros.online.alert_records import AlertRecord

#: ``schema`` of the journal's header line.
JOURNAL_SCHEMA = 1
#: Choices of ``on_corrupt``.
ON_CORRUPT = ('refuse', 'rotate')


class JournalError(DataError):
    """A journal that cannot be used (unreadable file, or a corrupt line with ``refuse``)."""


def default_journal_path(source_id: str) -> Path:
    """``$XDG_STATE_HOME/mhstp/alerts-<source_id>.jsonl`` (default ``~/.local/state``)."""
    base = os.environ.get('XDG_STATE_HOME') or str(Path.home() / '.local' / 'state')
    safe = ''.join(c if c.isalnum() or c in '-_.' else '_' for c in source_id) or 'default'
    return Path(base) / 'mhstp' / f'alerts-{safe}.jsonl'


class AlertJournal:
    """An open journal: the records read at start and an append handle.

    Attributes:
        path: the file.
        records: last version of each alert, by id, in first-seen order.
        next_seq: the next sequence number to hand out (1 for a new journal).
        n_lines: lines in the file (header included).
        warnings: what was found and repaired while opening (torn line, rotation).
    """

    def __init__(self, path: str | Path, *, max_records: int = 10000,
                 on_corrupt: str = 'refuse', warn: Callable[[str], None] | None = None
                 ) -> None:
        if on_corrupt not in ON_CORRUPT:
            raise ValueError(f'on_corrupt must be one of {ON_CORRUPT}, got {on_corrupt!r}')
        if max_records < 1:
            raise ValueError(f'max_records must be >= 1, got {max_records}')
        self.path = Path(path)
        self.max_records = int(max_records)
        self.records: dict[str, AlertRecord] = {}
        self.next_seq = 1
        self.n_lines = 0
        self.warnings: list[str] = []
        self._warn = warn or self.warnings.append
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._lock = self._take_lock()
        except OSError as exc:
            raise JournalError(f'cannot open the alert journal ({exc.strerror})',
                               self.path) from None
        try:
            self._load(on_corrupt)
            self._file = open(self.path, 'a', encoding='utf-8')  # noqa: SIM115 - kept open
        except OSError as exc:
            self._lock.close()
            raise JournalError(f'cannot open the alert journal ({exc.strerror})',
                               self.path) from None
        except BaseException:
            self._lock.close()
            raise
        if self.n_lines > self.max_records:
            self.compact()

    def _take_lock(self):  # noqa: ANN202 - an open file object
        lock = open(self.path.with_name(self.path.name + '.lock'), 'a')  # noqa: SIM115
        try:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            raise JournalError('the alert journal is in use by another process (another '
                               'danger_alert?): give each node its own journal_path or '
                               'source_id', self.path) from None
        return lock

    # -- reading ------------------------------------------------------------------------
    def _load(self, on_corrupt: str) -> None:
        if not self.path.exists():
            return
        raw = self.path.read_bytes()
        if not raw:
            return
        ends_with_newline = raw.endswith(b'\n')
        lines = raw.split(b'\n')
        if ends_with_newline:
            lines = lines[:-1]
        good_bytes = 0
        for number, line in enumerate(lines, start=1):
            try:
                self._take(json.loads(line.decode('utf-8')))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                if number < len(lines):
                    self._corrupt(on_corrupt, number, exc)
                    return
                self._warn(f'alert journal {self.path}:{number}: torn last line '
                           f'({len(line)} bytes of an interrupted write) skipped; the '
                           f'{len(self.records)} alerts before it are kept')
                self._truncate(good_bytes)
                return
            except DataError as exc:
                self._corrupt(on_corrupt, number, exc)
                return
            good_bytes += len(line) + 1
            self.n_lines += 1
        if not ends_with_newline:  # the record is whole, only its newline was not written
            with open(self.path, 'ab') as f:
                f.write(b'\n')
                f.flush()
                os.fsync(f.fileno())

    def _truncate(self, size: int) -> None:
        with open(self.path, 'r+b') as f:
            f.truncate(size)
            f.flush()
            os.fsync(f.fileno())

    def _take(self, data: Any) -> None:
        if not isinstance(data, dict):
            raise DataError(f'a JSON {type(data).__name__}, not an object')
        if data.get('kind') == 'journal':
            if data.get('schema') != JOURNAL_SCHEMA:
                raise DataError(f'journal schema {data.get("schema")!r}; this version reads '
                                f'{JOURNAL_SCHEMA}')
            seq = data.get('next_seq')
            if isinstance(seq, bool) or not isinstance(seq, int) or seq < 1:
                raise DataError(f'journal header with next_seq {seq!r}')
            self.next_seq = max(self.next_seq, seq)
            return
        record = AlertRecord.from_dict(data)
        self.records[record.id] = record
        self.next_seq = max(self.next_seq, record.seq + 1)

    def _corrupt(self, on_corrupt: str, number: int, exc: Exception) -> None:
        if on_corrupt == 'refuse':
            raise JournalError(
                f'line {number} is not an alert record ({exc}); the file was not written '
                'by this version or was damaged. Move it aside to start a new journal (the '
                'open alerts in it are then not re-published), or set journal_on_corrupt:='
                'rotate', self.path, number)
        stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
        aside = self.path.with_name(f'{self.path.name}.corrupt-{stamp}')
        os.replace(self.path, aside)
        self._warn(f'alert journal {self.path}:{number} is corrupt ({exc}); moved to '
                   f'{aside} and a new journal started: alerts in it are not re-published')
        self.records.clear()
        self.next_seq = 1
        self.n_lines = 0

    # -- writing ------------------------------------------------------------------------
    def open_records(self) -> list[AlertRecord]:
        """The alerts still open, by sequence number."""
        return sorted((r for r in self.records.values() if r.is_open), key=lambda r: r.seq)

    def append(self, record: AlertRecord) -> None:
        """Write one record as one line, flush and fsync; compact when over the limit.

        Raises:
            JournalError: the write failed (disk full, read-only); the record is still
                kept in memory.
        """
        self.records[record.id] = record
        self.next_seq = max(self.next_seq, record.seq + 1)
        try:
            self._file.write(record.to_json() + '\n')
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as exc:
            raise JournalError(f'cannot append alert {record.id} ({exc.strerror})',
                               self.path) from None
        self.n_lines += 1
        if self.n_lines > self.max_records:
            self.compact()

    def compact(self) -> None:
        """Rewrite the file with a header and the open alerts only (atomic rename)."""
        keep = self.open_records()
        tmp = self.path.with_name(self.path.name + '.tmp')
        header = {'kind': 'journal', 'schema': JOURNAL_SCHEMA, 'next_seq': self.next_seq,
                  'compacted': time.time()}
        try:
            with open(tmp, 'w', encoding='utf-8') as f:
                for line in _lines(header, keep):
                    f.write(line + '\n')
                f.flush()
                os.fsync(f.fileno())
            self._file.close()
            os.replace(tmp, self.path)
            _fsync_dir(self.path.parent)
            self._file = open(self.path, 'a', encoding='utf-8')  # noqa: SIM115
        except OSError as exc:
            raise JournalError(f'cannot compact the alert journal ({exc.strerror})',
                               self.path) from None
        self.records = {r.id: r for r in keep}
        self.n_lines = 1 + len(keep)

    def close(self) -> None:
        """Close the append handle and release the lock (every record is already on disk)."""
        self._file.close()
        self._lock.close()


def _lines(header: dict[str, Any], records: Iterable[AlertRecord]) -> Iterable[str]:
    yield json.dumps(header, sort_keys=True)
    for r in records:
        yield r.to_json()


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
