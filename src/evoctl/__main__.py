"""``python -m evoctl`` runs the command line."""

import sys

from evoctl.cli import main

sys.exit(main())
