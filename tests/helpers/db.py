"""Which databases a test runs on: every ``db_url`` test runs on SQLite and PostgreSQL unless marked."""

from __future__ import annotations

import pytest

# For tests of behaviour that does not depend on the database (validation, pages, the throttle): SQLite only.
ONLY_SQLITE = pytest.mark.parametrize("db_url", ["sqlite"], indirect=True)
