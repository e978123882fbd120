# A Zenoh router and the three pamcts nodes, all on one image (pamcts:0.1.0, built from the Dockerfile).
# The wire is secured: the one-shot `certs` service writes a CA, a certificate and a Zenoh config per role
# into the pamcts-certs volume (pamcts certs --keep: once), and every node is a client of the router over
# mutual TLS only, known by its certificate; the router's access control lets each role write only its own
# keys (docs/security.md). Each service names its role's config (ZENOH_CONFIG); the run (name, env, budget,
# period, router endpoint) is deploy/compose.toml, which every node reads (PAMCTS_CONFIG).
# docs/compose.md: start, health, inject and watch from the host or with `docker compose run`, REST.
#   docker compose up -d --wait
#   docker compose run --rm --no-deps -e ZENOH_CONFIG=/etc/pamcts/certs/operator.json5 agent \
#     inject --run compose --env frozenlake --set p=19/30
#   docker compose run --rm --no-deps agent watch --run compose --seconds 10
# tests/e2e/test_compose.py runs these exact commands and environments from an installed wheel, and
# tests/e2e/test_compose_engine.py with Docker's engine.

x-pamcts: &pamcts
  image: pamcts:0.1.0
  build:
    context: .
    args:
      TORCH_INDEX_URL: https://download.pytorch.org/whl/cpu
  init: true  # a real PID 1 reaps the agent's sweep children and forwards SIGTERM
  restart: on-failure
  volumes:  # the run's config, and the certificates and role configs (read-only)
    - ./deploy/compose.toml:/etc/pamcts/run.toml:ro
    - pamcts-certs:/etc/pamcts/certs:ro

x-health: &health
  interval: 5s
  timeout: 10s
  retries: 5
  start_period: 120s

services:
  certs:
    <<: *pamcts
    restart: "no"
    command: ["certs", "--out", "/etc/pamcts/certs", "--keep", "--router", "tls/router:7447"]
    volumes:
      - pamcts-certs:/etc/pamcts/certs
  router:
    <<: *pamcts
    depends_on:
      certs: {condition: service_completed_successfully}
    command: ["router", "--zenoh-config", "/etc/pamcts/certs/router.json5", "--listen", "tls/0.0.0.0:7447"]
    ports:
      - "127.0.0.1:7447:7447"
    healthcheck:
      <<: *health
      test: ["CMD", "pamcts", "health", "--node", "router", "--zenoh-config", "/etc/pamcts/certs/viewer.json5",
             "--connect", "tls/127.0.0.1:7447"]
  simulator:
    <<: *pamcts
    depends_on:
      router: {condition: service_healthy}
    command: ["simulator"]
    environment:
      PAMCTS_CONFIG: /etc/pamcts/run.toml
      ZENOH_CONFIG: /etc/pamcts/certs/simulator.json5
    volumes: &state  # also the state a restarted simulator and agent resume from (state_dir)
      - ./deploy/compose.toml:/etc/pamcts/run.toml:ro
      - pamcts-certs:/etc/pamcts/certs:ro
      - pamcts-state:/var/lib/pamcts
    healthcheck:
      <<: *health
      test: ["CMD", "pamcts", "health", "--node", "simulator", "--run", "compose", "--connect", "tls/router:7447"]
  detector:
    <<: *pamcts
    depends_on:
      router: {condition: service_healthy}
    command: ["detector"]
    environment:
      PAMCTS_CONFIG: /etc/pamcts/run.toml
      ZENOH_CONFIG: /etc/pamcts/certs/detector.json5
    healthcheck:
      <<: *health
      test: ["CMD", "pamcts", "health", "--node", "detector", "--run", "compose", "--connect", "tls/router:7447"]
  agent:
    <<: *pamcts
    depends_on:
      router: {condition: service_healthy}
      simulator: {condition: service_healthy}
    command: ["agent"]
    environment:
      PAMCTS_CONFIG: /etc/pamcts/run.toml
      ZENOH_CONFIG: /etc/pamcts/certs/agent.json5
    volumes: *state
    healthcheck:
      <<: *health
      test: ["CMD", "pamcts", "health", "--node", "agent", "--run", "compose", "--connect", "tls/router:7447"]
  # Optional (docker compose --profile rest up -d): zenohd with its REST plugin, a router linked to ours
  # with the viewer's identity (it may read, not write). `pamcts router` is a Python Zenoh session, which loads
  # no plugins, so it has no REST port.
  rest:
    image: eclipse/zenoh:1.10.2
    profiles: [rest]
    restart: on-failure
    depends_on:
      router: {condition: service_healthy}
    volumes:
      - pamcts-certs:/etc/pamcts/certs:ro
    command: ["--connect", "tls/router:7447", "--rest-http-port", "8000", "--no-multicast-scouting",
              "--cfg", "transport/link/tls/root_ca_certificate:\"/etc/pamcts/certs/ca.pem\"",
              "--cfg", "transport/link/tls/enable_mtls:true",
              "--cfg", "transport/link/tls/connect_certificate:\"/etc/pamcts/certs/viewer.pem\"",
              "--cfg", "transport/link/tls/connect_private_key:\"/etc/pamcts/certs/viewer-key.pem\""]
    ports:
      - "127.0.0.1:8000:8000"

volumes:
  pamcts-certs: {}  # the CA, the roles' certificates and keys, their Zenoh configs (the certs service)
  pamcts-state: {}  # the simulator's params in force and the agent's α per params (docs/compose.md)
