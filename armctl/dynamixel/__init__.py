"""The servo bus: Protocol 2.0 framing, control tables, the servo map (rad ↔ ticks), calibration, the link, pre-flight
setup, the Dynamixel backend, and the emulated bus (:mod:`.virtual_bus`)."""
