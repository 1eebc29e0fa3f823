"""The auv_bangbang simulator node (see :mod:`sim_node.sim_node`)."""
