"""`python -m hmpc` runs the command line."""

import sys

from hmpc.cli import main

sys.exit(main())
