"""Test infrastructure the tests and the service benchmarks share (a real ``sgtm serve`` process); never used by
the service itself."""
