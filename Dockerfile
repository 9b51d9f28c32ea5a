# syntax=docker/dockerfile:1
# ceci-planner: the HTTP sidecar (CPU torch build, one worker, non-root), for linux/amd64 and
# linux/arm64 (docs/operations.md):
#   docker build -t ceci-planner .
#   docker buildx build --platform linux/amd64,linux/arm64 -t ceci-planner .
#   docker run --rm -p 127.0.0.1:8000:8000 ceci-planner
#   curl -s localhost:8000/readyz

# ---- builder: a virtualenv with CPU torch and the project (build tools stay in this stage) ----
FROM python:3.11-slim AS builder
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1
# wordllama (the open vocabulary) has no arm64 wheel: pip builds it from its sdist, which needs
# a C and C++ compiler. They stay in this stage; the runtime stage copies only the venv.
ARG TARGETARCH
RUN if [ "$TARGETARCH" = "arm64" ]; then \
        apt-get update \
     && apt-get install -y --no-install-recommends gcc g++ \
     && rm -rf /var/lib/apt/lists/*; \
    fi
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
WORKDIR /src
# CPU-only wheel first, from PyTorch's index: the PyPI wheel would pull in the CUDA libraries.
# --no-deps: torch's dependencies come from PyPI with the pins of constraints.txt (next step),
# exactly as `make install` does.
RUN pip install --no-deps --index-url https://download.pytorch.org/whl/cpu torch==2.13.0
COPY constraints.txt pyproject.toml README.md ./
COPY model ./model
COPY planner ./planner
COPY service ./service
# A regular (non-editable) install with the Spark-DSG extra (Hydra graphs, Matterport3D import):
# the code, the taxonomy/mapping data and the shipped weights and card (package data) all land in
# site-packages. torch==2.13.0 in the constraints matches 2.13.0+cpu. On arm64, wordllama is
# built from its sdist here (tests/test_packaging.py lists what aarch64 builds from source).
RUN pip install -c constraints.txt '.[hydra]' \
 && python -c "from model.paths import DEFAULT_CHECKPOINT as p; assert p.is_file(), p"

# ---- runtime: the venv only ----
FROM python:3.11-slim
# CECI_HOST=0.0.0.0: inside the container the service must listen on all interfaces, or the
# published port cannot reach it (127.0.0.1 here is the container's own loopback). Keep the host
# side private by publishing on the host's loopback: `-p 127.0.0.1:8000:8000`.
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    CECI_HOST=0.0.0.0 \
    CECI_PORT=8000 \
    CECI_LOG_LEVEL=info
RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin ceci
COPY --from=builder /opt/venv /opt/venv
# GET /viewer is off here unless CECI_VIEWER=true, since the container binds 0.0.0.0; its page
# and example graphs are package data, in the venv.
USER ceci
WORKDIR /home/ceci
EXPOSE 8000
# Ready = the model is loaded (GET /readyz is 503 until then, and urlopen raises on it).
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:' + os.environ.get('CECI_PORT', '8000') + '/readyz', timeout=4)"]
# One uvicorn worker: one copy of the model. Scale with more containers, not more workers.
CMD ["ceci", "serve"]
