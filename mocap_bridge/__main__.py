"""``python -m mocap_bridge --scenario RESOLVED.json --run-id ID``."""

import sys

from mocap_bridge.node import main

sys.exit(main())
