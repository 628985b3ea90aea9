rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 6400000000
  files:
  - duration:
      nanoseconds: 6400000000
    message_count: 10
    path: demo_01.mcap
    starting_time:
      nanoseconds_since_epoch: 1793000061100000000
  message_count: 10
  relative_file_paths:
  - demo_01.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1793000061100000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 10
    topic_metadata:
      name: /annotations/action_segments
      offered_qos_profiles: []
      serialization_format: cdr
      type: ttm_msgs/msg/ActionSegment
      type_description_hash: 
        RIHS01_db2ac578e63219be7098756aa86f44db5d35cf6be91aae36f83cca992d064093
  version: 9
