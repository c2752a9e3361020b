"""Routers by domain, mounted under /api by the app factory."""
