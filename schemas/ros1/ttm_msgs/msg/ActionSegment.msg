# One labelled action of one hand in one demonstration (ROS 1: ttm_msgs/ActionSegment).
string demo_id
string hand          # "left" or "right"
string verb
string object        # "" when the action has no object
time start
time end
