"""The `decalbench` command's first lines: stops are wired before the heavy imports (numpy, the
Vulkan binding), so a Ctrl-C or a batch system's SIGTERM at any moment ends in one line."""
from __future__ import annotations

import sys

from harness import stops
from harness.stops import Terminated, exit_status, install_stop_handlers  # noqa: F401 (the entry's interface)


def main(argv=None) -> int:
    install_stop_handlers()
    try:
        from harness import cli
        return cli.main(argv)
    except KeyboardInterrupt as exc:  # a stop before the command started: nothing was written
        stops.handled()
        print(f"decalbench: {'terminated' if isinstance(exc, Terminated) else 'interrupted'}", file=sys.stderr)
        return exit_status(exc)


def run() -> int:
    """main() for a process of its own: once it has said how it ended, a late signal cannot turn
    that into a kill (see stops.ignore_late_stops)."""
    try:
        return main()
    finally:
        stops.ignore_late_stops()


if __name__ == "__main__":
    sys.exit(run())
