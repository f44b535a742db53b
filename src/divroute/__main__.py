"""``python -m divroute``: the ``divroute`` command."""

import sys

from ._console import main

sys.exit(main())
