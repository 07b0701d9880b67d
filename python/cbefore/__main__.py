"""``python -m cbefore`` runs the CLI."""

import sys

from cbefore.cli import main

sys.exit(main())
