"""The simulated Rollo: its kinematics and noisy wheels with mocap samples of its pose (``robot``,
``kinematics``: pure), behind a loopback UDP port on the wall clock (``server``) with a NatNet
stand-in for OptiTrack Motive (``natnet_server``)."""
