"""Stops: a Ctrl-C or a batch system's SIGTERM becomes a KeyboardInterrupt, so what was measured
is committed and the exit status says which signal it was. Below the command line (harness.cli
and harness.entry both use it), and imports nothing heavy, so it can be wired first.

A stop is also remembered: Python drops an exception raised inside a weakref callback or a
`__del__` ("Exception ignored in ..."), and a stop that lands there (an import's module-lock
callback, for one) would otherwise let the command run to its end as if nothing was asked.
`check()` raises such a lost stop again at the next safe point."""
from __future__ import annotations

import signal


class Terminated(KeyboardInterrupt):
    """SIGTERM (a Slurm time limit, `kill`): stopped like Ctrl-C, so what was measured is
    committed, the folder's lock released, and the exit status says which signal it was."""


_asked: int | None = None  # the signal of a stop asked for and not yet handled by the command line


def _on_sigterm(signum, frame):
    global _asked
    _asked = signum
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM ends the process at once
    raise Terminated()


def _on_sigint(signum, frame):
    global _asked
    _asked = signum
    raise KeyboardInterrupt()


def install_stop_handlers():
    if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
        signal.signal(signal.SIGTERM, _on_sigterm)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _on_sigint)


def check():
    """Raise the stop that was asked for if it was lost on the way (see the module docstring)."""
    if _asked is not None:
        raise Terminated() if _asked == signal.SIGTERM else KeyboardInterrupt()


def handled():
    """The command line has reported the stop: it is not raised again."""
    global _asked
    _asked = None


def ignore_late_stops():
    """The exit status is decided: a signal from now on is ignored. The interpreter puts the
    default action back for a handled signal while it shuts down, and a stop then killed the
    process (exit -15 or -2) after it had said how it ended."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, signal.SIG_IGN)
        except (ValueError, OSError):  # not the main thread: nothing to change
            pass


def exit_status(exc: KeyboardInterrupt) -> int:
    return 128 + signal.SIGTERM if isinstance(exc, Terminated) else 130
