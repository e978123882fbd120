# One image for the three nodes (the router is eclipse/zenoh).
FROM python:3.11-slim
WORKDIR /app
# For a CPU-only image point pip at a CPU wheel index of your choice (PIP_INDEX_URL build arg).
ARG PIP_INDEX_URL
RUN pip install --no-cache-dir torch==2.13.0
COPY pyproject.toml README.md ./
COPY agent agent
COPY simulator_node simulator_node
COPY change_detector change_detector
COPY schemas schemas
COPY checkpoints checkpoints
RUN pip install --no-cache-dir .
ENTRYPOINT ["pamcts"]
