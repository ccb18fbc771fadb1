# Subscription QoS of `ros2 bag record` for every panto topic and /clock:
#   ros2 bag record -s mcap --regex '^/clock$|^/panto/.*' \
#       --qos-profile-overrides-path $(ros2 pkg prefix panto_ros)/share/panto_ros/config/bag_qos.yaml
# KEEP_ALL: a recorder that lags loses nothing (rosbag2 defaults to KEEP_LAST 10).
# Generated from panto_ros/middleware/topics.py by panto_ros.ros_launch.bag_qos_overrides().
/panto/catenary/stiffness:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/framework/state:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/head/state:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/contact/force:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/damper/kinematics:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/damper/force:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/sim/status:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/sim/timing:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/bench/status:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/bench/temperature:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/bench/fault:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/bench/delay:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/estop:
  history: keep_all
  reliability: reliable
  durability: volatile
/panto/recorder/status:
  history: keep_all
  reliability: reliable
  durability: volatile
/clock:
  history: keep_all
  reliability: reliable
  durability: volatile
