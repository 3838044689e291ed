"""ROS 2 node simulating the two-link arm with the liquid-filled tank."""
