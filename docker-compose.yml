# etcnet on Docker: a router, a supervisor and the six agents of the paper's example.
# Docker has no multicast: every session connects to tcp/router:7447 explicitly.
# Run: docker compose up --build; the report lands in the 'runs' volume (runs/compose).
x-etcnet: &etcnet
  build: .
  image: etcnet:latest

services:
  router:
    <<: *etcnet
    command: ["etcnet", "router", "-l", "tcp/0.0.0.0:7447"]

  agent1:
    <<: *etcnet
    depends_on: [router]
    command: ["etcnet", "agent", "scenarios/paper.toml", "--id", "1", "--run", "compose", "-e", "tcp/router:7447"]

  agent2:
    <<: *etcnet
    depends_on: [router]
    command: ["etcnet", "agent", "scenarios/paper.toml", "--id", "2", "--run", "compose", "-e", "tcp/router:7447"]

  agent3:
    <<: *etcnet
    depends_on: [router]
    command: ["etcnet", "agent", "scenarios/paper.toml", "--id", "3", "--run", "compose", "-e", "tcp/router:7447"]

  agent4:
    <<: *etcnet
    depends_on: [router]
    command: ["etcnet", "agent", "scenarios/paper.toml", "--id", "4", "--run", "compose", "-e", "tcp/router:7447"]

  agent5:
    <<: *etcnet
    depends_on: [router]
    command: ["etcnet", "agent", "scenarios/paper.toml", "--id", "5", "--run", "compose", "-e", "tcp/router:7447"]

  agent6:
    <<: *etcnet
    depends_on: [router]
    command: ["etcnet", "agent", "scenarios/paper.toml", "--id", "6", "--run", "compose", "-e", "tcp/router:7447"]

  supervisor:
    <<: *etcnet
    depends_on: [router]
    command: ["etcnet", "run", "scenarios/paper.toml", "--external", "--run-id", "compose", "-e", "tcp/router:7447", "--out", "/runs/compose"]
    volumes:
      - runs:/runs

volumes:
  runs: {}
