"""The ROS adapters: the only subpackage that imports rospy, messages or dynamic_reconfigure."""
