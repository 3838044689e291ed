"""slosh_model: the pouring system's physics (Table I, eq. (1)), trajectories and integrator.

Pure Python (numpy/scipy); no ROS import anywhere in this package.
"""
