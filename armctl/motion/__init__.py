"""How the arm moves, safely: plans, trajectories and their files, the safety gate, the Backend protocol, the controller, teleop logic."""
