"""The arm as a network service over Zenoh, wire-compatible with ROS 2 (rmw_zenoh): see :mod:`armctl.remote.server`."""
