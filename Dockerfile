# The SGTM service (simulator backend) for docker-compose.yml; PostgreSQL runs beside it.
FROM python:3.11-slim
RUN apt-get update -qq && apt-get install -y -qq --no-install-recommends libgl1 libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY server ./server
# A wheel install: the dashboard and the migrations are package data inside server/.
RUN pip install --no-cache-dir . && rm -rf /app/server
ENV SGTM_DATA_DIR=/data
VOLUME /data
EXPOSE 8000
# 0.0.0.0 inside the container only; compose publishes the port on the host's loopback.
CMD ["sgtm", "serve", "--host", "0.0.0.0", "--port", "8000"]
