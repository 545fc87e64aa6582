"""The arm as data: the description file (TOML) parsed into a frozen :class:`~armctl.model.arm.Arm`, and the servo catalogue."""
