"""How the arm moves, safely: plans (:mod:`.planning`, :mod:`.tracking`), the trajectory value and its files
(:mod:`.trajectory`, :mod:`.trajectory_file`), the safety gate (:mod:`.gate`), the Backend interface and
:func:`~.backend.make_backend`, the control loop (:mod:`.controller`), teleop logic and plots."""
