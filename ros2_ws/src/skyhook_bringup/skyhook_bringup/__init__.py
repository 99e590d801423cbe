"""Bringup of the skyhook rig: the rig plan, the project launcher, the node processes and the
controller's network link (network_link)."""
