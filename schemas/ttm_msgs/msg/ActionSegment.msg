# One labelled action of one hand in one demonstration (ROS 2: ttm_msgs/msg/ActionSegment).
string demo_id
string hand          # "left" or "right"
string verb
string object        # "" when the action has no object
builtin_interfaces/Time start
builtin_interfaces/Time end
