"""ROS 2 adapters around the core library; the only package that imports rclpy."""
