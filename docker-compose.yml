# A lab's deployment: PostgreSQL, one web process without a job runner, simulation workers (replicas) and, with
# the robot profile, the one worker that drives the YuMi and PhoXi. `scripts/run-cluster.sh` starts the same
# topology as local processes where Docker is not available. Docs: docs/service-and-api.md.
#
#   SGTM_ADMIN_PASSWORD=... docker compose up -d                      # api + 2 simulation workers
#   docker compose --profile robot up -d                               # and the robot worker (needs ./lab/lab.toml)

x-sgtm: &sgtm
  build: .
  image: sgtm:latest
  restart: unless-stopped
  environment: &sgtm-env
    SGTM_DATABASE_URL: postgresql://sgtm:${SGTM_DB_PASSWORD:-sgtm}@postgres:5432/sgtm
    SGTM_DATA_DIR: /data
  volumes:
    - data:/data
  depends_on:
    postgres:
      condition: service_healthy

services:
  postgres:
    image: postgres:16
    restart: unless-stopped
    environment:
      POSTGRES_USER: sgtm
      POSTGRES_PASSWORD: ${SGTM_DB_PASSWORD:-sgtm}
      POSTGRES_DB: sgtm
    volumes:
      - pgdata:/var/lib/postgresql/data
    ports:
      - "127.0.0.1:5432:5432"  # on the host's loopback only: for the robot worker, which runs on the host network
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U sgtm -d sgtm"]
      interval: 5s
      timeout: 3s
      retries: 20

  api:
    <<: *sgtm
    command: ["sgtm", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-runner"]
    environment:
      <<: *sgtm-env
      SGTM_ADMIN_PASSWORD: ${SGTM_ADMIN_PASSWORD:?set SGTM_ADMIN_PASSWORD for the first admin}
    ports:
      - "127.0.0.1:8000:8000"  # behind the lab's HTTPS proxy
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 5

  worker-sim:
    <<: *sgtm
    command: ["sgtm", "worker", "--kinds", "sim,train", "--slots", "2"]
    environment:
      <<: *sgtm-env
      SGTM_WORKER_ALIVE_FILE: /tmp/sgtm-worker.alive
    deploy:
      replicas: 2
    healthcheck:  # the worker touches the file every 10 s while its runner runs
      test: ["CMD-SHELL", "test -n \"$$(find /tmp/sgtm-worker.alive -mmin -1 2>/dev/null)\""]
      interval: 30s
      timeout: 5s
      retries: 3

  worker-robot:
    <<: *sgtm
    profiles: ["robot"]
    command: ["sgtm", "worker", "--kinds", "robot", "--name", "yumi", "--robot-config", "/lab/lab.toml"]
    environment:
      <<: *sgtm-env
      SGTM_DATABASE_URL: postgresql://sgtm:${SGTM_DB_PASSWORD:-sgtm}@127.0.0.1:5432/sgtm
      SGTM_WORKER_ALIVE_FILE: /tmp/sgtm-worker.alive
    network_mode: host  # RWS and GigE Vision on the lab's robot network; the database through its published port
    volumes:
      - data:/data
      - ./lab:/lab:ro
    healthcheck:
      test: ["CMD-SHELL", "test -n \"$$(find /tmp/sgtm-worker.alive -mmin -1 2>/dev/null)\""]
      interval: 30s
      timeout: 5s
      retries: 3

volumes:
  pgdata:
  data:
