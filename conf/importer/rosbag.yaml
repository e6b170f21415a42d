# format=rosbag: ROS 1 (.bag) or ROS 2 (folder with metadata.yaml) bags, one block each (docs/import.md).
wrench_topic: /ft_sensor/wrench   # geometry_msgs/WrenchStamped from the handle's force/torque sensor
pose_topic: /mocap/handle/pose    # geometry_msgs/PoseStamped or TransformStamped, or a tf2_msgs/TFMessage topic (/tf)
pose_frame: null                  # the handle's child frame on a TF topic
follower_pose_topic: null         # optional: the follower's trunk, same types → follower_X, follower_Y, follower_heading
follower_pose_frame: null         # the trunk's child frame when follower_pose_topic is a TF topic
follower_max_gap_s: ${pipeline.gaps.max_gap_s}  # trunk poses further apart than this are not bridged: NaN, then
                                  #   filled, split or voided by pipeline.gaps like the handle's (orientation by slerp)
time: header                      # header (the messages' stamps) or receive (the bag's receive times)
clock: shared                     # shared: both topics' stamps on one clock give the lag | separate: two hosts' clocks
                                  #   (then pipeline.align.method=xcorr finds the lag from the alignment bumps)
