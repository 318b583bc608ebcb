"""`python -m loadersim`: the same as the `loadersim` command."""

import sys

from loadersim.cli import main

sys.exit(main())
