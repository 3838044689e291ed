"""Process supervision and the pytest harness of the slosh nodes (no ROS launch needed)."""
