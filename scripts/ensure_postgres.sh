#!/usr/bin/env bash
# The database tests run against a real PostgreSQL at 127.0.0.1:5432. Start it when it is installed but down;
# install it (Debian's package) when it is missing. Skipped when SGTM_TEST_PG_URL points elsewhere.
set -euo pipefail
if [ -n "${SGTM_TEST_PG_URL:-}" ]; then exit 0; fi
ready() { command -v pg_isready >/dev/null 2>&1 && pg_isready -q -h 127.0.0.1 -p 5432; }
ready && exit 0
if ! command -v pg_ctlcluster >/dev/null 2>&1; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql
fi
for v in $(ls /etc/postgresql 2>/dev/null); do
  pg_ctlcluster --skip-systemctl-redirect "$v" main start || true
done
for _ in $(seq 1 30); do ready && break; sleep 1; done
ready || { echo "ensure_postgres: PostgreSQL did not start on 127.0.0.1:5432" >&2; exit 1; }
# a fresh install authenticates TCP clients by password: give the tests' user the password they send
if command -v runuser >/dev/null 2>&1; then
  runuser -u postgres -- psql -q -c "ALTER USER postgres PASSWORD 'postgres'" >/dev/null 2>&1 || true
  runuser -u postgres -- createdb test >/dev/null 2>&1 || true
fi
