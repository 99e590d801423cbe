"""What every skyhook rig package shares: the contract between the nodes and the node plumbing.

Plain modules (no rclpy): `errors`, `stamps`, `topics`, `delay_models`, `vehicle`, `wire`,
`messages`, `parameters`, `parameter_names`, `sequence`, `publishers`, `dds_profile`. rclpy
modules: `ros` (the one adapter to rclpy internals) and `node_support`.
"""
