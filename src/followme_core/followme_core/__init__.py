"""Pure FollowMe core: geodesy, formations, protocol state machines, control laws, radio channel model
and error metrics.  No rclpy."""

__version__ = "0.1.0"
