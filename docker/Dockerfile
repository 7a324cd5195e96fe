# syntax=docker/dockerfile:1
# One image for the whole squeal stack: the API (`squeal-service serve`, the default command),
# the Dask scheduler (`dask scheduler`) and the Dask workers (`dask worker tcp://...`), which
# import `squeal_model` from the same installed package.
#
# Build from the repository root:   docker build -f docker/Dockerfile -t squeal:latest .

ARG PYTHON_IMAGE=python:3.11-slim

# ---------------------------------------------------------------------------------------------
# build: a virtual environment in /opt/venv with the dependencies, then the package itself.
FROM ${PYTHON_IMAGE} AS build

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1

RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH

WORKDIR /src

# Dependencies first, from the project metadata alone: this layer is rebuilt only when
# pyproject.toml changes, not when the code does.
COPY pyproject.toml docker/requirements.py ./
RUN python requirements.py pyproject.toml --extra service --build > requirements.txt \
    && pip install --no-cache-dir -r requirements.txt

# Then the code: the core and the service (with its Alembic migrations as package data).
COPY README.md ./
COPY squeal_model/ squeal_model/
COPY service/ service/
RUN pip install --no-cache-dir --no-deps --no-build-isolation . \
    && python -c "import squeal_model, service.app, service.cli, distributed" \
    && squeal --help > /dev/null \
    && squeal-service --help > /dev/null \
    && dask scheduler --help > /dev/null

# ---------------------------------------------------------------------------------------------
# runtime: the slim base, the virtual environment, a non-root user.
FROM ${PYTHON_IMAGE} AS runtime

LABEL org.opencontainers.image.title="squeal" \
      org.opencontainers.image.description="squeal pin-on-disc squeal model: API service, Dask scheduler and Dask worker" \
      org.opencontainers.image.licenses="MIT"

ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    SQUEAL_HOST=0.0.0.0 \
    SQUEAL_PORT=8000

RUN groupadd --system --gid 10001 squeal \
    && useradd --system --uid 10001 --gid squeal --home-dir /home/squeal --create-home --shell /usr/sbin/nologin squeal

COPY --from=build /opt/venv /opt/venv
COPY --chmod=0755 docker/healthcheck.py /usr/local/bin/squeal-healthcheck

USER 10001:10001
WORKDIR /home/squeal

# 8000: API; 8786: Dask scheduler; 8787: Dask scheduler HTTP (health, metrics).
EXPOSE 8000 8786 8787

# The API's /healthz; the compose file gives the scheduler and the workers their own checks.
HEALTHCHECK --interval=15s --timeout=5s --start-period=30s --retries=3 CMD ["squeal-healthcheck"]

CMD ["squeal-service", "serve"]
