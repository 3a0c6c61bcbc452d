"""The ROS 2 nodes: thin rclpy wrappers over the core (simulator, identifier, recorder, player)."""

from road_id.nodes.import_guard import guard_node_imports

guard_node_imports()  # before anything heavy: a Ctrl-C while a node imports is a quiet exit 0
