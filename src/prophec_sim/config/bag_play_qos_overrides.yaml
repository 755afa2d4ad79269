# QoS overrides for `ros2 bag play --qos-profile-overrides-path <this file>`: rosbag2 replays with
# history depth 10 unless told otherwise; these latched topics keep a whole episode (depth 1000;
# statuses and errors 100; map infos 16, one per floor of a building), so a node started while (or after) a bag plays still receives every message.
# A building's floor maps (/prophec/map/<floor_id>, as many as it has floors) need no entry: depth 1 fits the
# default, and rosbag2 replays them transient local from their recorded offered QoS.
# Generated from prophec_msgs_py.topics (prophec_sim.bags.rosbag2_mcap.play_qos_overrides; a test compares).
/prophec/scene_graph:
  history: keep_last
  depth: 1000
  reliability: reliable
  durability: transient_local
/prophec/map_info:
  history: keep_last
  depth: 16
  reliability: reliable
  durability: transient_local
/prophec/arrival:
  history: keep_last
  depth: 1000
  reliability: reliable
  durability: transient_local
/prophec/observation:
  history: keep_last
  depth: 1000
  reliability: reliable
  durability: transient_local
/prophec/episode_status:
  history: keep_last
  depth: 100
  reliability: reliable
  durability: transient_local
/prophec/errors:
  history: keep_last
  depth: 100
  reliability: reliable
  durability: transient_local
