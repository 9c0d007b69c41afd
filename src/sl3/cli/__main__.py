"""`python -m sl3.cli ...` (what torchrun runs): the same entry point as the `sl3` command."""

import sys

from sl3.cli import main

sys.exit(main())
