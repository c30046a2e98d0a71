"""Stopping a long job cleanly: on SIGTERM or Ctrl-C, finish the step, checkpoint, then exit.

A batch scheduler (SLURM, Kubernetes, ``timeout``) ends a job with SIGTERM, a user with Ctrl-C.
Inside :func:`stop_on_signals`, the first of either only *asks* the job to stop: the job checks
:attr:`StopRequest.signal` between its steps, writes its checkpoint and raises
:class:`Stopped`, so nothing computed since the last periodic checkpoint is lost. A second
signal stops the process at once, as without the handler. A signal that the process ignores
(Ctrl-C in a job started in the background with ``&``) stays ignored.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)


@dataclass
class StopRequest:
    """Set by :func:`stop_on_signals`: the number of the signal that asked to stop, or ``None``."""

    signal: int | None = None

    @property
    def name(self) -> str:
        return signal.Signals(self.signal).name if self.signal is not None else "nothing"


class Stopped(Exception):
    """A job stopped on a signal after writing a checkpoint it resumes from.

    ``signal``: the signal's number (the conventional exit code is ``128 + signal``).
    """

    def __init__(self, message: str, signal_number: int) -> None:
        super().__init__(message)
        self.signal = signal_number


@contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """Within the block, SIGTERM and SIGINT set the yielded request instead of ending the process.

    Handlers can only be installed from the main thread; elsewhere (a worker thread) the request
    is yielded and never set. The previous handlers come back when the block ends.
    """
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return
    previous = {}

    def restore() -> None:
        for number, handler in previous.items():
            signal.signal(number, handler)

    def ask_to_stop(number: int, frame) -> None:
        if request.signal is not None:  # asked twice: what the signal did before, now
            restore()
            signal.raise_signal(number)  # Ctrl-C: KeyboardInterrupt; SIGTERM: the process ends
            return
        request.signal = number
        print(
            f"\n{request.name}: stopping after the current step and writing a checkpoint "
            f"(send {request.name} again to stop at once)",
            file=sys.stderr,
            flush=True,
        )

    for number in STOP_SIGNALS:
        handler = signal.getsignal(number)
        if handler is signal.SIG_IGN:
            continue
        previous[number] = handler
        signal.signal(number, ask_to_stop)
    try:
        yield request
    finally:
        restore()


__all__ = ["STOP_SIGNALS", "StopRequest", "Stopped", "stop_on_signals"]
