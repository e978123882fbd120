# A Zenoh router and the three pamcts nodes, all on one image (pamcts:0.1.0, built from the Dockerfile).
# Docker does not pass UDP multicast, so every node is a client of the router (ZENOH_MODE, ZENOH_CONNECT).
# The run (name, env, budget, period, Zenoh mode and router) is deploy/compose.toml, which every node reads
# (PAMCTS_CONFIG); the healthchecks name the same run.
# docs/compose.md: start, health, inject and watch from the host or with `docker compose run`, REST.
#   docker compose up -d --wait
#   pamcts inject --run compose --env frozenlake --set p=19/30 --mode client --connect tcp/127.0.0.1:7447
#   docker compose run --rm --no-deps agent watch --run compose --seconds 10
# tests/e2e/test_compose.py runs these exact commands and environments from an installed wheel.

x-pamcts: &pamcts
  image: pamcts:0.1.0
  build:
    context: .
    args:
      TORCH_INDEX_URL: https://download.pytorch.org/whl/cpu
  init: true  # a real PID 1 reaps the agent's sweep children and forwards SIGTERM
  restart: on-failure
  environment:
    PAMCTS_CONFIG: /etc/pamcts/run.toml
  volumes:
    - ./deploy/compose.toml:/etc/pamcts/run.toml:ro

x-health: &health
  interval: 5s
  timeout: 10s
  retries: 5
  start_period: 120s

services:
  router:
    <<: *pamcts
    environment: {}
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "127.0.0.1:7447:7447"
    healthcheck:
      <<: *health
      test: ["CMD", "pamcts", "health", "--node", "router", "--connect", "tcp/127.0.0.1:7447"]
  simulator:
    <<: *pamcts
    depends_on:
      router: {condition: service_healthy}
    command: ["simulator"]
    volumes: &state  # the run's config, and the state a restarted simulator and agent resume from (state_dir)
      - ./deploy/compose.toml:/etc/pamcts/run.toml:ro
      - pamcts-state:/var/lib/pamcts
    healthcheck:
      <<: *health
      test: ["CMD", "pamcts", "health", "--node", "simulator", "--run", "compose", "--mode", "client", "--connect",
             "tcp/router:7447"]
  detector:
    <<: *pamcts
    depends_on:
      router: {condition: service_healthy}
    command: ["detector"]
    healthcheck:
      <<: *health
      test: ["CMD", "pamcts", "health", "--node", "detector", "--run", "compose", "--mode", "client", "--connect",
             "tcp/router:7447"]
  agent:
    <<: *pamcts
    depends_on:
      router: {condition: service_healthy}
      simulator: {condition: service_healthy}
    command: ["agent"]
    volumes: *state
    healthcheck:
      <<: *health
      test: ["CMD", "pamcts", "health", "--node", "agent", "--run", "compose", "--mode", "client", "--connect",
             "tcp/router:7447"]
  # Optional (docker compose --profile rest up -d): zenohd with its REST plugin, a router linked to ours.
  # `pamcts router` is a Python Zenoh session, which loads no plugins, so it has no REST port.
  rest:
    image: eclipse/zenoh:1.10.2
    profiles: [rest]
    restart: on-failure
    depends_on:
      router: {condition: service_healthy}
    command: ["--connect", "tcp/router:7447", "--rest-http-port", "8000", "--no-multicast-scouting"]
    ports:
      - "127.0.0.1:8000:8000"

volumes:
  pamcts-state: {}  # the simulator's params in force and the agent's α per params (docs/compose.md)
