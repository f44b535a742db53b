"""``python -m divroute``: the ``divroute`` command."""

import sys

from ._console import main

if __name__ == "__main__":
    sys.exit(main())
