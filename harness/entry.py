"""The `decalbench` command's first lines: stops are wired before the heavy imports (numpy, the
Vulkan binding), so a Ctrl-C or a batch system's SIGTERM at any moment ends in one line."""
from __future__ import annotations

import sys

from harness.stops import Terminated, exit_status, install_stop_handlers  # noqa: F401 (the entry's interface)


def main(argv=None) -> int:
    install_stop_handlers()
    try:
        from harness import cli
        return cli.main(argv)
    except KeyboardInterrupt as exc:  # a stop before the command started: nothing was written
        print("decalbench: interrupted", file=sys.stderr)
        return exit_status(exc)


if __name__ == "__main__":
    sys.exit(main())
