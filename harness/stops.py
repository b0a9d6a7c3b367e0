"""Stops: a Ctrl-C or a batch system's SIGTERM becomes a KeyboardInterrupt, so what was measured
is committed and the exit status says which signal it was. Below the command line (harness.cli
and harness.entry both use it), and imports nothing heavy, so it can be wired first."""
from __future__ import annotations

import signal


class Terminated(KeyboardInterrupt):
    """SIGTERM (a Slurm time limit, `kill`): stopped like Ctrl-C, so what was measured is
    committed, the folder's lock released, and the exit status says which signal it was."""


def _on_sigterm(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM ends the process at once
    raise Terminated()


def install_stop_handlers():
    if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
        signal.signal(signal.SIGTERM, _on_sigterm)


def exit_status(exc: KeyboardInterrupt) -> int:
    return 128 + signal.SIGTERM if isinstance(exc, Terminated) else 130

