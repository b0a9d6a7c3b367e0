"""The `decalbench` command's first lines: stops are wired before the heavy imports (numpy, the
Vulkan binding), so a Ctrl-C or a batch system's SIGTERM at any moment ends in one line."""
from __future__ import annotations

import signal
import sys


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


def main(argv=None) -> int:
    install_stop_handlers()
    try:
        from harness import cli
        return cli.main(argv)
    except KeyboardInterrupt as exc:  # a stop before the command started: nothing was written
        print("decalbench: interrupted", file=sys.stderr)
        return exit_status(exc)


if __name__ == "__main__":  # `python -m harness.entry`: the one module object, so its Terminated is cli's
    from harness.entry import main as _main
    sys.exit(_main())
