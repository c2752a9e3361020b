"""Robot layer: the BimanualRobot and DepthCamera protocols, typed faults, kinematics, sim and hardware drivers."""
