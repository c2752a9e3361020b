"""SGTM cable-untangling service: simulator, robot drivers, perception, policy and web service."""

__version__ = "0.1.0"
