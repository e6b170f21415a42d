# @package _global_
# format=rosbag: a ROS 1 / ROS 2 bag with WrenchStamped and PoseStamped (or TF) topics.
# Reader options: conf/importer/rosbag.yaml (H5). Header stamps on both topics share one clock.
defaults:
  - override /importer: rosbag
format: rosbag
pipeline:
  align:
    method: none         # one clock for both topics; set xcorr if the sensor's stamps come from another host
