"""CasADi's warnings, caught while a property is checked and summarised once in its finding.

CasADi writes its warnings (``CasADi - <time> WARNING("NLP is overconstrained ...") [file:line]``,
``... NaN detected ...``) through Python's ``sys.stderr``. A check may trigger the same warning
dozens of times (one per solve); raw, they bury the one line a user needs. :func:`caught` replaces
``sys.stderr`` by a filter for the duration of one check: CasADi's warning lines are kept (without
their time stamps, each distinct text once, with a count), everything else passes through."""
from __future__ import annotations

import re
import sys
import threading
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

_WARNING = re.compile(r"^CasADi - \S+ \S+ WARNING\(\"?(?P<text>.*?)\"?\)(?: \[[^\]]*\])?\s*$")


class _Filter:
    """A stand-in for sys.stderr that keeps CasADi's warning lines and passes the rest on."""

    def __init__(self, target: TextIO):
        self.target, self.pending, self.warnings = target, "", Counter[str]()

    def write(self, text: str) -> int:
        self.pending += text
        while "\n" in self.pending:
            line, self.pending = self.pending.split("\n", 1)
            match = _WARNING.match(line)
            if match:
                self.warnings[match.group("text")] += 1
            else:
                self.target.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        self.target.flush()

    def finish(self) -> None:
        """The text after the last newline: a warning is counted, anything else written out."""
        if self.pending:
            self.write("\n")
        self.target.flush()

    def __getattr__(self, name):      # isatty, fileno, encoding ... of the real stream
        return getattr(self.target, name)


@contextmanager
def caught() -> Iterator[Counter[str]]:
    """Catch CasADi's warnings on sys.stderr for the duration of the block; yields their counts.

    Only in the main thread: sys.stderr is one object for the whole process, so in a worker thread
    (a threaded Dask worker) the block runs with stderr untouched and an empty count."""
    if threading.current_thread() is not threading.main_thread():
        yield Counter()
        return
    original = sys.stderr
    stream = _Filter(original)
    sys.stderr = stream
    try:
        yield stream.warnings
    finally:
        stream.finish()
        if sys.stderr is stream:
            sys.stderr = original


def summary(warnings: Counter[str]) -> str | None:
    """One sentence for a finding's notes, or None when CasADi said nothing."""
    if not warnings:
        return None
    parts = [text.rstrip(".") + (f" ({count}x)" if count > 1 else "") for text, count in warnings.most_common()]
    return f"CasADi warned during this check (each message once): {'; '.join(parts)}."
