# QoS overrides for the stock player: `ros2 bag play BAG --qos-profile-overrides-path play_qos.yaml`.
# rosbag2's player takes reliability and durability from a bag's offered QoS but its own
# keep-last 10 history; a controller that falls behind a burst would then lose states.
# With these the player keeps every message it has not delivered, as the rig's writers do
# (keep-last 100,000, docs/design.md#qos).
/plant/state:
  history: keep_all
  reliability: reliable
  durability: volatile
/road/profile:
  history: keep_all
  reliability: reliable
  durability: volatile
/damper/command:
  history: keep_all
  reliability: reliable
  durability: volatile
/plant/signals:
  history: keep_all
  reliability: reliable
  durability: volatile
