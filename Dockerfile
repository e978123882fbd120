# One image, pamcts:0.1.0, for the certs service, the router and the three nodes (docker-compose.yml runs
# it five times).
FROM python:3.11-slim

# torch alone comes from this index: by default the CPU wheels (the PyPI torch==2.13.0 is the multi-GB
# CUDA build). For CUDA: docker compose build --build-arg TORCH_INDEX_URL=https://download.pytorch.org/whl/cu128
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
# Where that index cannot be reached: a page of wheels that holds the CPU torch (an HTTP folder listing), e.g.
# --build-arg TORCH_FIND_LINKS=http://172.17.0.1:8765/ (tests/e2e/test_compose_engine.py serves one so): torch
# alone from there, its dependencies from PyPI.
ARG TORCH_FIND_LINKS=
RUN if [ -n "$TORCH_FIND_LINKS" ]; then \
      pip install --no-cache-dir --no-index --no-deps --find-links "$TORCH_FIND_LINKS" torch==2.13.0 \
        --trusted-host "$(echo "$TORCH_FIND_LINKS" | sed -E 's#^[a-z]+://([^/:]+).*#\1#')" \
      && pip install --no-cache-dir torch==2.13.0; \
    else pip install --no-cache-dir --index-url "$TORCH_INDEX_URL" torch==2.13.0; fi

# The rest from PyPI (the index above is not used again). The checkpoints are package data
# (agent/checkpoints), so they are installed with the package; the sources are removed after.
COPY pyproject.toml README.md /src/
COPY agent /src/agent
COPY simulator_node /src/simulator_node
COPY change_detector /src/change_detector
COPY schemas /src/schemas
RUN pip install --no-cache-dir /src && rm -rf /src

RUN useradd --create-home --uid 1000 pamcts && install -d -o pamcts /var/lib/pamcts /etc/pamcts/certs
# The named volumes mounted there (docker-compose.yml) take these directories' owner: the nodes' state_dir, and
# the certificates the certs service writes.
USER pamcts
WORKDIR /home/pamcts
ENV PYTHONUNBUFFERED=1 NUMBA_CACHE_DIR=/home/pamcts/.cache/numba
# Compiled once here into numba's disk cache, so a container's first start loads instead of compiling.
RUN pamcts warm
ENTRYPOINT ["pamcts"]
CMD ["--help"]
