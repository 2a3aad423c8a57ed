# etcnet on Docker: a router, N agents (replicas of one service; the paper's example's six by
# default) and the supervisor, one image (Dockerfile). Docker has no multicast: every session
# connects to the router's endpoint explicitly.
#
#   docker compose up --build          (or docker-compose up --build, Compose 1.29)
#   SCENARIO=scenarios/ring10.toml docker compose up --scale agent=10
#
# The supervisor decides when the run is over: at T it stops the agents (they exit 0), writes
# the report to the 'runs' volume (/runs/$RUN_ID) and exits; the router serves this one run and
# exits once the supervisor is gone, so 'up' returns by itself. An agent that crashes is started
# again by Docker (restart: on-failure) and resumes from its checkpoint on the 'checkpoints'
# volume (--resume). Variables (environment or .env), with their defaults:
#   RUN_ID=compose  SCENARIO=scenarios/paper.toml  AGENTS=6 (the scenario's N; or --scale agent=N)
#   SCALE=1  RULE=predictor  INIT=relay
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

  agent:
    # one service, N replicas: each claims an id at its join (--id auto; docs/wire.md section 8)
    # and gets one no live agent holds; restarted by Docker, it gets its own back with its
    # checkpoint. 'docker compose up --scale agent=N' with a SCENARIO of N agents.
    <<: *agent
    command: ["etcnet", "agent", "${SCENARIO:-scenarios/paper.toml}", "--id", "auto", "--run", "${RUN_ID:-compose}",
              "--rule", "${RULE:-predictor}", "--init", "${INIT:-relay}", "-e", "${ROUTER:-tcp/router:7447}",
              "--checkpoint", "/checkpoints", "--resume"]
    deploy:
      replicas: ${AGENTS:-6}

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
