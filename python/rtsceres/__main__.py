"""``python -m rtsceres``: the command-line interface."""

import sys

from rtsceres.cli import main

sys.exit(main())
