"""The ``divroute`` command's entry point: the command-line module and everything it imports
load here, so that a Ctrl-C while they load ends like one during a command (a message and
exit status 130), not with a traceback from inside an import."""

from __future__ import annotations

import sys


def main() -> int:
    try:
        from .cli import main as cli_main
    except KeyboardInterrupt:
        print("divroute: interrupted", file=sys.stderr)
        return 130
    return cli_main()
