"""ROS 2 service node and client for the metaheuristic PID tuning."""
