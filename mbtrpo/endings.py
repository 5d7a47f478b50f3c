"""How a command ends when it is stopped from outside, as a Unix tool does.

- Ctrl-C (SIGINT) and SIGTERM (``kill``, ``timeout``) print one line, ``mbtrpo CMD:
  interrupted`` or ``terminated``, instead of a traceback; SIGTERM is raised as
  :class:`Terminated` where the command is, so that its ``finally`` blocks run (a temporary
  file of a write under way is removed). The console script then ends *by* that signal
  (:func:`end_by_signal`), so that a shell loop over ``mbtrpo run`` stops at Ctrl-C.
- A reader of standard output that goes away (``mbtrpo summary | head``) ends the command
  quietly with 141, as SIGPIPE would (:func:`reader_gone`).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from mbtrpo.errors import EXIT_INTERRUPTED

EXIT_TERMINATED = 143
"""128 + SIGTERM."""
SIGPIPE_EXIT = 141
"""128 + SIGPIPE: what a shell reports for a tool ended by a closed pipe."""


class Terminated(BaseException):
    """SIGTERM, raised in the main thread where the command is."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated


@contextmanager
def sigterm_raises(wanted: bool) -> Iterator[None]:
    """Within, SIGTERM raises :class:`Terminated`, if ``wanted``, in the main thread, and not
    over a SIGTERM the caller chose to ignore; the handler found is put back after."""
    if not (
        wanted
        and threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGTERM) is not signal.SIG_IGN
    ):
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:  # a handler installed from C reads back as None: the default then
        signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def reader_gone() -> int:
    """The reader of standard output went away: stop quietly, as a Unix tool ended by SIGPIPE
    does. Python flushes stdout once more at exit, which would fail again, so stdout is
    pointed at /dev/null first."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is no file (a test's capture): nothing to flush
        pass
    return SIGPIPE_EXIT


_ENDED_BY = {EXIT_INTERRUPTED: signal.SIGINT, EXIT_TERMINATED: signal.SIGTERM}


def end_by_signal(code: int) -> None:
    """After a command that returned ``code``: for 130 (Ctrl-C) and 143 (SIGTERM), end the
    process by that signal, as a tool without handlers would (bash stops a loop at Ctrl-C only
    when its child died by SIGINT); otherwise return."""
    ended_by = _ENDED_BY.get(code)
    if ended_by is None:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    signal.signal(ended_by, signal.SIG_DFL)
    os.kill(os.getpid(), ended_by)
