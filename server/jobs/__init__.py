"""The persisted job runner: an atomic-claim queue in the database, worker processes for simulated trials, one
serial slot for the robot, heartbeats and crash recovery."""
