"""Perception: segmentation, visual tracing, the physical-tracing stop condition and detector backends.

Knows frames and pixels only: nothing here imports the robot, the simulator or the SGTM policy.
"""
