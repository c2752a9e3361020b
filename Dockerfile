# One image for the web process and every worker of docker-compose.yml (each service picks its command).
FROM python:3.11-slim
# OpenCV and MuJoCo's rendering libraries; open3d loads libusb-1.0 at import
RUN apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        libgl1 libglib2.0-0 libgomp1 libusb-1.0-0 && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY server ./server
# A wheel install: the dashboard, the migrations and the shipped models are package data inside server/. The ml
# extra (torch) serves the learned perception backend.
RUN pip install --no-cache-dir '.[ml]' && rm -rf /app/server
ENV SGTM_DATA_DIR=/data
VOLUME /data
EXPOSE 8000
# 0.0.0.0 inside the container only; compose publishes the port on the host's loopback.
CMD ["sgtm", "serve", "--host", "0.0.0.0", "--port", "8000"]
