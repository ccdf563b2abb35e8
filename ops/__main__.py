"""`python -m ops` is the `ops` command."""

import sys

from ops.cli import main

sys.exit(main())
