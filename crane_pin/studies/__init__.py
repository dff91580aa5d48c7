"""Parameter studies built on the simulator (``crane-pin study``)."""
