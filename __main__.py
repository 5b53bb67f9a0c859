"""``python -m domino_grid <command> ...``: see cli.py."""

import sys

from .cli import main

sys.exit(main(sys.argv[1:]))
