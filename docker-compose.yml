# A Zenoh router and the three pamcts nodes. Docker does not pass UDP multicast, so every node
# connects to the router explicitly, in client mode. Change the run name / env / budget here.
# Inject a change from the host:  pamcts inject --run compose --env frozenlake --set p=19/30 \
#                                   --mode client --connect tcp/127.0.0.1:7447
services:
  router:
    image: eclipse/zenoh:1.10.2
    ports:
      - "127.0.0.1:7447:7447"
  simulator:
    build: .
    depends_on: [router]
    environment:
      ZENOH_MODE: client
      ZENOH_CONNECT: tcp/router:7447
    command: ["simulator", "--env", "frozenlake", "--run", "compose", "--period-ms", "50", "--agent-budget-ms", "20"]
  detector:
    build: .
    depends_on: [router]
    environment:
      ZENOH_MODE: client
      ZENOH_CONNECT: tcp/router:7447
    command: ["detector", "--env", "frozenlake", "--run", "compose", "--sigma", "p=0.02"]
  agent:
    build: .
    depends_on: [router]
    environment:
      ZENOH_MODE: client
      ZENOH_CONNECT: tcp/router:7447
    command: ["agent", "--env", "frozenlake", "--run", "compose", "--budget-ms", "20", "--period-ms", "50"]
