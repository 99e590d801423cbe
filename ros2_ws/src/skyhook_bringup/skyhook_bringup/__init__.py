"""Bringup of the skyhook rig: the rig plan, the project launcher and the node processes."""
