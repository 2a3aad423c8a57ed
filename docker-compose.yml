# etcnet on Docker: a router, the six agents of a 6-agent scenario (the paper's example by
# default) and the supervisor, one image (Dockerfile). Docker has no multicast: every session
# connects to the router's endpoint explicitly.
#
#   docker compose up --build          (or docker-compose up --build, Compose 1.29)
#
# The supervisor decides when the run is over: at T it stops the agents (they exit 0), writes
# the report to the 'runs' volume (/runs/$RUN_ID) and exits; the router serves this one run and
# exits once the supervisor is gone, so 'up' returns by itself. An agent that crashes is started
# again by Docker (restart: on-failure) and resumes from its checkpoint on the 'checkpoints'
# volume (--resume). Variables (environment or .env), with their defaults:
#   RUN_ID=compose  SCENARIO=scenarios/paper.toml  SCALE=1  RULE=predictor  INIT=relay
#   ROUTER=tcp/router:7447 (the endpoint every session connects to; another host's router: docs/deployment.md)
#   ROUTER_PUBLISH=127.0.0.1:7447 (where the host publishes the router's port; 0.0.0.0:7447 for other hosts)
#   BASE=python:3.11-slim (the image to build on)  IMAGE=etcnet:latest (the image's tag)
x-etcnet: &etcnet
  build:
    context: .
    args:
      BASE: ${BASE:-python:3.11-slim}
  image: ${IMAGE:-etcnet:latest}
  restart: on-failure

x-agent: &agent
  <<: *etcnet
  depends_on:
    router:
      condition: service_healthy
  volumes:
    - checkpoints:/checkpoints

services:
  router:
    <<: *etcnet
    command: ["etcnet", "router", "-l", "tcp/0.0.0.0:7447", "--exit-after-run", "${RUN_ID:-compose}"]
    ports:
      - "${ROUTER_PUBLISH:-127.0.0.1:7447}:7447"
    healthcheck:
      # the listener is up: sessions can open (agents would wait for it anyway, but nothing
      # should be counted as started against a router that is not there)
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 7447), 2).close()"]
      interval: 1s
      timeout: 3s
      retries: 60

  agent1:
    <<: *agent
    command: ["etcnet", "agent", "${SCENARIO:-scenarios/paper.toml}", "--id", "1", "--run", "${RUN_ID:-compose}",
              "--rule", "${RULE:-predictor}", "--init", "${INIT:-relay}", "-e", "${ROUTER:-tcp/router:7447}",
              "--checkpoint", "/checkpoints", "--resume"]

  agent2:
    <<: *agent
    command: ["etcnet", "agent", "${SCENARIO:-scenarios/paper.toml}", "--id", "2", "--run", "${RUN_ID:-compose}",
              "--rule", "${RULE:-predictor}", "--init", "${INIT:-relay}", "-e", "${ROUTER:-tcp/router:7447}",
              "--checkpoint", "/checkpoints", "--resume"]

  agent3:
    <<: *agent
    command: ["etcnet", "agent", "${SCENARIO:-scenarios/paper.toml}", "--id", "3", "--run", "${RUN_ID:-compose}",
              "--rule", "${RULE:-predictor}", "--init", "${INIT:-relay}", "-e", "${ROUTER:-tcp/router:7447}",
              "--checkpoint", "/checkpoints", "--resume"]

  agent4:
    <<: *agent
    command: ["etcnet", "agent", "${SCENARIO:-scenarios/paper.toml}", "--id", "4", "--run", "${RUN_ID:-compose}",
              "--rule", "${RULE:-predictor}", "--init", "${INIT:-relay}", "-e", "${ROUTER:-tcp/router:7447}",
              "--checkpoint", "/checkpoints", "--resume"]

  agent5:
    <<: *agent
    command: ["etcnet", "agent", "${SCENARIO:-scenarios/paper.toml}", "--id", "5", "--run", "${RUN_ID:-compose}",
              "--rule", "${RULE:-predictor}", "--init", "${INIT:-relay}", "-e", "${ROUTER:-tcp/router:7447}",
              "--checkpoint", "/checkpoints", "--resume"]

  agent6:
    <<: *agent
    command: ["etcnet", "agent", "${SCENARIO:-scenarios/paper.toml}", "--id", "6", "--run", "${RUN_ID:-compose}",
              "--rule", "${RULE:-predictor}", "--init", "${INIT:-relay}", "-e", "${ROUTER:-tcp/router:7447}",
              "--checkpoint", "/checkpoints", "--resume"]

  supervisor:
    <<: *etcnet
    restart: "no"
    depends_on:
      router:
        condition: service_healthy
    command: ["etcnet", "run", "${SCENARIO:-scenarios/paper.toml}", "--external", "--run-id", "${RUN_ID:-compose}",
              "--rule", "${RULE:-predictor}", "--init", "${INIT:-relay}", "--scale", "${SCALE:-1}",
              "-e", "${ROUTER:-tcp/router:7447}", "--out", "/runs/${RUN_ID:-compose}"]
    volumes:
      - runs:/runs

volumes:
  runs: {}
  checkpoints: {}
