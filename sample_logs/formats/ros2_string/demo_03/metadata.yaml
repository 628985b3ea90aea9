rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 7600000000
  files:
  - duration:
      nanoseconds: 7600000000
    message_count: 10
    path: demo_03.db3
    starting_time:
      nanoseconds_since_epoch: 1793000181600000000
  message_count: 10
  relative_file_paths:
  - demo_03.db3
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1793000181600000000
  storage_identifier: sqlite3
  topics_with_message_count:
  - message_count: 10
    topic_metadata:
      name: /annotations/action_segments
      offered_qos_profiles: []
      serialization_format: cdr
      type: std_msgs/msg/String
      type_description_hash: 
        RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  version: 9
