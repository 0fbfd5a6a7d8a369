"""Ctrl-C held back while a short piece of work that must finish runs."""

from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager


@contextmanager
def interrupts_deferred(what: str):
    """Within the block a first SIGINT is only noted (yields a dict whose "n" counts them)
    and announced on stderr; a second raises KeyboardInterrupt at once. Outside the main
    thread (a Dask worker) signals are left alone. `what`: the work, for the message."""
    noted = {"n": 0}
    if threading.current_thread() is not threading.main_thread():
        yield noted
        return

    def handler(signum, frame):
        noted["n"] += 1
        if noted["n"] > 1:
            raise KeyboardInterrupt
        print(f"drake-cito: interrupt noted; {what} first (Ctrl-C again to abandon it)",
              file=sys.stderr, flush=True)

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield noted
    finally:
        signal.signal(signal.SIGINT, previous)
