"""Noticing that a keyframe file changed on disk, an editor's atomic save included.

:class:`FileWatcher` compares the file's inode, modification time and size each time it is
checked; it has no thread and never sleeps: the caller checks it (``trajgen run --watch``
does, every 10 ms of stream time, from the streamer's tick callback; a ``stat`` costs
microseconds, and a save is then seen 10-20 ms after it). An editor that saves by writing a
temporary file and renaming it over the original gives the path a new inode: seen. One that
truncates and rewrites in place changes the modification time and size: seen, once the file
has stopped changing for `settle` consecutive checks, so a half-written file is not read. A
file that is missing for a moment (between an editor's unlink and rename) is waited for.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

__all__ = ["FileWatcher"]

Signature = tuple[int, int, int, int]


class FileWatcher:
    """Report, once per change, that a file on disk changed and has settled.

    Parameters
    ----------
    path : str or Path
        The file to watch (it may be missing at times).
    settle : int, optional
        Consecutive checks the new state must be seen unchanged before it is reported
        (``>= 1``). Default 2.
    """

    def __init__(self, path: str | Path, *, settle: int = 2) -> None:
        if isinstance(settle, bool) or not isinstance(settle, int) or settle < 1:
            raise ValueError(f"settle must be an int >= 1, got {settle!r}")
        self._path = Path(path)
        self._settle = settle
        self._reported = self._signature()
        self._candidate = self._reported
        self._seen = 0
        self._changes = 0
        self._checked = time.perf_counter()  # the last check
        self._unseen = self._checked  # the last check that did not see the candidate yet
        self._edited = self._first = self._checked

    @property
    def path(self) -> Path:
        """The watched file."""
        return self._path

    @property
    def edited_at(self) -> float:
        """When the change last reported was made (``time.perf_counter()``): the file's
        modification time, put between the last check that did not see it and the first that
        did (an mtime an editor or a copy set to the past says nothing about the save)."""
        return self._edited

    @property
    def changes(self) -> int:
        """Changes reported so far."""
        return self._changes

    def _signature(self) -> Signature | None:
        try:
            st = os.stat(self._path)
        except (FileNotFoundError, NotADirectoryError):
            return None
        return (st.st_dev, st.st_ino, st.st_mtime_ns, st.st_size)

    def check(self) -> bool:
        """Whether the file changed since the last reported state and has settled.

        Returns True once per change; a file that vanished is not a change (it is waited for).
        """
        sig = self._signature()
        before, self._checked = self._checked, time.perf_counter()
        if sig is None or sig == self._reported:
            self._candidate, self._seen = sig, 0
            return False
        if sig != self._candidate:
            self._candidate, self._seen = sig, 1
            self._unseen, self._first = before, self._checked
        else:
            self._seen += 1
        if self._seen < self._settle:
            return False
        self._reported = sig
        self._seen = 0
        self._changes += 1
        # the mtime (wall clock) on the perf_counter clock, within when it can have happened
        mtime = self._checked - (time.time() - sig[2] * 1e-9)
        self._edited = min(max(mtime, self._unseen), self._first)
        return True
