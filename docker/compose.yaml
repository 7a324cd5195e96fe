# The squeal stack: the API on PostgreSQL, running its studies on a Dask cluster.
#
#   cp docker/.env.example docker/.env        # then set POSTGRES_PASSWORD
#   docker compose -f docker/compose.yaml up -d --build --scale dask-worker=4
#   docker compose -f docker/compose.yaml run --rm api squeal-service keys create --name admin
#
# Every container runs the same image (docker/Dockerfile). Values come from docker/.env; see
# docker/.env.example and docs/deploy.md. Only the API is published on the Docker host
# (API_PUBLISH_ADDRESS:API_PUBLISH_PORT); the other services stay inside the compose network.

x-squeal-image: &squeal-image
  image: ${SQUEAL_IMAGE:-squeal:latest}
  build:
    context: ..
    dockerfile: docker/Dockerfile
  restart: unless-stopped

services:
  postgres:
    image: ${POSTGRES_IMAGE:-postgres:17}
    restart: unless-stopped
    environment:
      POSTGRES_USER: ${POSTGRES_USER:-squeal}
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in docker/.env (copy docker/.env.example)}
      POSTGRES_DB: ${POSTGRES_DB:-squeal}
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      # Over TCP: during its first-start initialisation the server listens on its Unix socket only.
      test: ["CMD-SHELL", "pg_isready --host=127.0.0.1 --username=\"$${POSTGRES_USER}\" --dbname=\"$${POSTGRES_DB}\""]
      interval: 5s
      timeout: 5s
      retries: 12
      start_period: 10s

  dask-scheduler:
    <<: *squeal-image
    command:
      - dask
      - scheduler
      - --host
      - 0.0.0.0
      - --port
      - "${DASK_SCHEDULER_PORT:-8786}"
      - --dashboard-address
      - 0.0.0.0:${DASK_HTTP_PORT:-8787}
    healthcheck:
      test: ["CMD", "squeal-healthcheck", "http://127.0.0.1:${DASK_HTTP_PORT:-8787}/health"]
      interval: 5s
      timeout: 5s
      retries: 12
      start_period: 10s

  dask-worker:
    <<: *squeal-image
    # Scale with `--scale dask-worker=N`: no container_name, no published ports.
    command:
      - dask
      - worker
      - tcp://dask-scheduler:${DASK_SCHEDULER_PORT:-8786}
      - --host
      - 0.0.0.0
      - --nworkers
      - "1"
      - --nthreads
      - "${DASK_WORKER_THREADS:-1}"
      - --memory-limit
      - ${DASK_WORKER_MEMORY_LIMIT:-auto}
      - --dashboard-address
      - 0.0.0.0:0
    depends_on:
      dask-scheduler:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "squeal-healthcheck", "--dask-worker", "tcp://dask-scheduler:${DASK_SCHEDULER_PORT:-8786}"]
      interval: 10s
      timeout: 10s
      retries: 6
      start_period: 15s

  api:
    <<: *squeal-image
    command: ["squeal-service", "serve"]
    environment:
      SQUEAL_DATABASE_URL: postgresql+psycopg://${POSTGRES_USER:-squeal}:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in docker/.env (copy docker/.env.example)}@postgres:5432/${POSTGRES_DB:-squeal}
      SQUEAL_DASK_SCHEDULER: tcp://dask-scheduler:${DASK_SCHEDULER_PORT:-8786}
      SQUEAL_RUNNER: dask
      SQUEAL_HOST: 0.0.0.0
      SQUEAL_PORT: ${SQUEAL_PORT:-8000}
      SQUEAL_CHUNK_SAMPLES: ${SQUEAL_CHUNK_SAMPLES:-1024}
      SQUEAL_LOG_LEVEL: ${SQUEAL_LOG_LEVEL:-info}
    ports:
      - ${API_PUBLISH_ADDRESS:-127.0.0.1}:${API_PUBLISH_PORT:-8000}:${SQUEAL_PORT:-8000}
    # The API follows the cluster (it recounts the workers' threads every 2 s and keeps twice as many
    # chunks in flight), so it needs no workers to start and no restart after `--scale dask-worker=N`.
    depends_on:
      postgres:
        condition: service_healthy
      dask-scheduler:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "squeal-healthcheck", "http://127.0.0.1:${SQUEAL_PORT:-8000}/healthz"]
      interval: 10s
      timeout: 5s
      retries: 6
      start_period: 30s

volumes:
  postgres-data:
