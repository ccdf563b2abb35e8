"""``python -m thruster_driver --scenario RESOLVED.json --run-id ID``."""

import sys

from thruster_driver.node import main

sys.exit(main())
