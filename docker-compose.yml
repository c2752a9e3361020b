# The multi-user deployment: the service with PostgreSQL. `docker compose up`, then open http://localhost:8000/.
# The admin password is printed once in the service's log on first start (or set SGTM_ADMIN_PASSWORD below).
services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: sgtm
      POSTGRES_PASSWORD: sgtm
      POSTGRES_DB: sgtm
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U sgtm -d sgtm"]
      interval: 2s
      retries: 30
  sgtm:
    build: .
    depends_on:
      postgres:
        condition: service_healthy
    environment:
      SGTM_DATABASE_URL: postgresql://sgtm:sgtm@postgres:5432/sgtm
      SGTM_WORKERS: "2"
      # SGTM_ADMIN_PASSWORD: choose-one
    volumes:
      - sgtmdata:/data
    ports:
      - "127.0.0.1:8000:8000"  # loopback only; put a TLS reverse proxy in front to open it to the lab
volumes:
  pgdata:
  sgtmdata:
