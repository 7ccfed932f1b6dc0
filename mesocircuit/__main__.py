"""`python -m mesocircuit ...`: the command line (mesocircuit/cli.py), as the `mesocircuit` script runs it."""

import sys

from mesocircuit.cli import main

sys.exit(main())
