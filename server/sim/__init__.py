"""MuJoCo world of the paper's workspace: cable rod, table, pinch-cage grippers, knot topology, start states."""
