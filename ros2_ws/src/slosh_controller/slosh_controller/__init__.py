"""ROS 2 node for the partial-inverse-dynamics plus PID sloshing controller."""
