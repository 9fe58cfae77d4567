"""``python -m socialrow`` runs the CLI."""

import sys

from socialrow.cli import main

sys.exit(main())
