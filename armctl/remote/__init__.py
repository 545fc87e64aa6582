"""The arm as a network service over Zenoh, wire-compatible with ROS 2 (rmw_zenoh).

==============  ===================================================================================================
module          job
==============  ===================================================================================================
``keys``        rmw_zenoh key expressions and liveliness tokens, Jazzy type hashes; armctl's own keys
``attachment``  the per-sample attachment rmw_zenoh expects (sequence number, timestamp, GID)
``messages``    CDR of JointState / PoseStamped / JointTrajectory through rosbags, decoded with bounds
``requests``    the JSON (or CDR) request bodies, decoded with bounds into SI values
``lease``       one commanding client at a time, and the dead-man
``stream``      streamed targets played on the arm's clock (the jitter buffer)
``control``     the served control loop: one thread, one Controller, one gate
``jobs``        the motions it runs (jog, trajectory, gripper, torque)
``server``      ``ArmServer``: the Zenoh side of ``armctl serve``
``client``      ``ArmClient``: watch, lease, command
``backend``     ``RemoteBackend``: a served arm as a Backend for a local Controller
``discovery``   ``list_served_arms`` through liveliness tokens
``transport``   Zenoh sessions (peer mode, no multicast scouting, optional configuration file)
==============  ===================================================================================================

Nothing here is imported by ``import armctl``; the ``remote`` extra brings ``eclipse-zenoh`` and ``rosbags``.
"""
