"""gait_manager_node."""
