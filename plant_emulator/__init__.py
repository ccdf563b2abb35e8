"""Plant emulator: the robot and the water (thesis Ch. 2).

`Plant(description, config)` steps the vehicle's dynamics (vehicle/) with the actuators of `actuators.py`;
`PlantConfig` holds the switches, the water, the integrator and the `ideal` / `lab` profiles. Pure logic: the
Zenoh node is `plant_emulator.node`.
"""

from .config import PlantConfig
from .plant import LinkStates, Plant, PlantState

__all__ = ["LinkStates", "Plant", "PlantConfig", "PlantState"]
