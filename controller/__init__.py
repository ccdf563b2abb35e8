"""Controller library and node (thesis Ch. 3-7).

Pure logic (no Zenoh): references, surfaces, laws (controller.laws), HOSMO, presets, and

- controller.ekf: `Ekf`, `EkfParams` — error-state EKF on the kinematic model (2.6), gated;
- controller.srmtp: `Task`, `srmtp`, `damped_pinv`, `null_projector`, task builders — (7.6), (2.13), (7.29);
- controller.allocation: `allocate`, `AllocationParams`, `thrust_to_command` — (2.2), Figure 4.4;
- controller.config: `ControllerConfig` — the scenario's [controller] section;
- controller.core: `Controller` — one tick: estimate (EKF or HOSMO) -> reference -> (SRMTP) -> law ->
  allocation (-> HOSMO prediction with the delivered force).

controller.node wires `Controller` to the bus (`python -m controller`).
"""
