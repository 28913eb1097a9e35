"""Ctrl-C and SIGTERM while a run is in progress in the main thread.

The first of either raises where the run is (KeyboardInterrupt, or Terminated for SIGTERM),
so the run ends as an interruption and finishes its log. Every later one is ignored while any
`stops()` block is still open: a second Ctrl-C must not cut short the log's finishing or the
summary the user waits for. Outside the main thread (where Python runs no signal handler)
`stops()` changes nothing.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Terminated(BaseException):
    """SIGTERM reached a run (a BaseException, as KeyboardInterrupt: no `except Exception` takes it)."""


_open = 0  # stops() blocks open in this process
_stopped = False  # a stop has been raised since the outermost block opened


def _handler(signum, frame) -> None:
    global _stopped
    if _stopped:
        return  # the run is already ending: let it finish its log
    _stopped = True
    raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt


@contextmanager
def stops(then_exit: bool = False):
    """Within the block, Ctrl-C and SIGTERM stop the run once (see the module docstring).
    then_exit: the process ends after the block (a command), so once a stop came, later ones
    stay ignored to the end instead of interrupting the interpreter's own shutdown."""
    global _open, _stopped
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, _handler) for sig in SIGNALS}
    _open += 1
    try:
        yield
    finally:
        _open -= 1
        stopped = _stopped
        # the handlers first: a stop arriving while the flag is reset must find them in place
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_IGN if then_exit and stopped else handler)
        if _open == 0:
            _stopped = False
