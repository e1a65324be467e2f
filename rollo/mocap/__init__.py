"""Motion capture: the NatNet protocol (``natnet``: decode and encode, pure), the NatNet client
(``client``: sockets, clock mapping, unicast and multicast) and the 2016 preprocessor
(``preprocess``: mocap samples → filter measurements)."""
