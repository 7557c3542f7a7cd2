"""The elementary rotations, re-exported from :mod:`bt_assembly.geometry` (where they live, below
the controller and the skills); this name stays importable."""

from bt_assembly.geometry import rot_x, rot_y, rot_z, tilt_from_rotation

__all__ = ["rot_x", "rot_y", "rot_z", "tilt_from_rotation"]
