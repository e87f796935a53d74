"""``python -m hgm`` runs the command line."""

import sys

from hgm.cli import main

sys.exit(main())
