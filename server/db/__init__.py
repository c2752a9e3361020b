"""Persistence: SQLAlchemy models, the engine/session factory, migrations and account secrets."""
