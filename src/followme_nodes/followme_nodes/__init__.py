"""Thin rclpy nodes for FollowMe: master, slave, MAVLink bridge, mcap recorder and replay, and the followme
command line."""

__version__ = "0.1.0"
