"""Helpers shared by the road_id nodes (parameters, health, start-up); rclpy-side only."""
