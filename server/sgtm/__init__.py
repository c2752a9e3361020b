"""The SGTM algorithm: primitives, policy, trial runner, metrics and failure modes (paper §IV–V)."""
