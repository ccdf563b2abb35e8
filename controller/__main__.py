"""``python -m controller --scenario RESOLVED.json --run-id ID`` (see controller/node.py)."""

import sys

from controller.node import main

sys.exit(main())
