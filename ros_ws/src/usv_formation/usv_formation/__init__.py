"""ROS-free formation core shared by the simulator, the policy nodes, the trainer and tools.

Only numpy, PyYAML and the standard library are imported here, so that training, offline
evaluation and the ROS 2 node graph run the very same dynamics, geometry and MDP.
"""
