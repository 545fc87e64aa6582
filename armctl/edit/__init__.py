"""Trajectory editing: a trajectory's tool path through a deformation (:mod:`.path_edit`) and deformation files."""
