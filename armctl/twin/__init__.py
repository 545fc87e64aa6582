"""The arm in MuJoCo: the MJCF model generated from an Arm, rendering, the MuJoCo backend, the twin behind the virtual bus."""
