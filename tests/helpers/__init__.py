"""Helpers the tests share (imported as modules; conftest files hold only fixtures)."""
