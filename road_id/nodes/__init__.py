"""The ROS 2 nodes: thin rclpy wrappers over the core (simulator, identifier, recorder, player)."""
