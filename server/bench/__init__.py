"""Benchmarks that combine layers (simulated scenes scored by perception); each prints figures, none asserts."""
