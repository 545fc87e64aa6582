"""The servo bus, bottom up: Protocol 2.0 framing (:mod:`.protocol2`, :mod:`.packet_stream`), the control table
(:mod:`.control_table` over the e-Manual data in :mod:`.control_table_data`), the servo map (rad ↔ ticks,
:mod:`.servo_map`), calibration, the link (:mod:`.link`), what connect checks and sets (:mod:`.preflight`,
:mod:`.units`, :mod:`.torque`, :mod:`.watchdog`), the advice on its errors (:mod:`.hints`), the Dynamixel backend
(:mod:`.backend`), and the emulated bus (:mod:`.virtual_bus`)."""
