"""``python -m plant_emulator --scenario RESOLVED.json --run-id ID``."""

import sys

from plant_emulator.node import main

sys.exit(main())
