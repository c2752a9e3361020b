#!/usr/bin/env bash
# The docker-compose topology as local processes: PostgreSQL, one web process without a job runner, and N
# simulation workers sharing its database and data directory. Ctrl-C (or SIGTERM) stops them all.
#
#   scripts/run-cluster.sh [--port 8000] [--workers 2] [--slots 1] [--data-dir data-cluster] [--database sgtm_cluster]
#
# SGTM_CLUSTER_PG (default postgresql://postgres:postgres@127.0.0.1:5432) names the PostgreSQL server.
set -euo pipefail
cd "$(dirname "$0")/.."

PORT=8000 WORKERS=2 SLOTS=1 DATA=data-cluster DB=sgtm_cluster
while [ $# -gt 0 ]; do
  case "$1" in
    --port) PORT="$2"; shift 2 ;;
    --workers) WORKERS="$2"; shift 2 ;;
    --slots) SLOTS="$2"; shift 2 ;;
    --data-dir) DATA="$2"; shift 2 ;;
    --database) DB="$2"; shift 2 ;;
    *) echo "run-cluster: unknown argument $1 (see the header of $0)" >&2; exit 2 ;;
  esac
done
case "$DB" in *[!A-Za-z0-9_]* | "") echo "run-cluster: --database takes letters, digits and _" >&2; exit 2 ;; esac

[ -x .venv/bin/sgtm ] || bash scripts/bootstrap.sh
bash scripts/ensure_postgres.sh
SERVER="${SGTM_CLUSTER_PG:-postgresql://postgres:postgres@127.0.0.1:5432}"
URL="$SERVER/$DB"
.venv/bin/python - "$SERVER/postgres" "$DB" <<'PY'
import asyncio, sys
import asyncpg
async def main(server, name):
    conn = await asyncpg.connect(server)
    try:
        if not await conn.fetchval("SELECT 1 FROM pg_database WHERE datname = $1", name):
            await conn.execute(f'CREATE DATABASE "{name}"')
    finally:
        await conn.close()
asyncio.run(main(*sys.argv[1:]))
PY
.venv/bin/sgtm db upgrade --database-url "$URL"
mkdir -p "$DATA"

PIDS=()
stop() {
  trap - EXIT INT TERM
  for p in "${PIDS[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap stop EXIT INT TERM

.venv/bin/sgtm serve --no-runner --port "$PORT" --database-url "$URL" --data-dir "$DATA" &
PIDS+=($!)
for i in $(seq 1 "$WORKERS"); do
  .venv/bin/sgtm worker --kinds sim,train --slots "$SLOTS" --name "sim-$i" --database-url "$URL" --data-dir "$DATA" &
  PIDS+=($!)
done
echo "run-cluster: api on http://127.0.0.1:$PORT/ and $WORKERS workers on $URL (Ctrl-C stops them)"
# one process ending ends the cluster: a half-running topology is worse than a clean stop
wait -n
