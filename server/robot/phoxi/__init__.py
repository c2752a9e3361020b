"""Photoneo PhoXi: a small synchronous backend interface (GenICam through harvesters, or a fake), the calibration
file, and the ``DepthCamera`` adapter that runs a backend off the event loop."""
