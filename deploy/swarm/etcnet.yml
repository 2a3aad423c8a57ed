# etcnet on a Docker Swarm: a router, N agents (replicas of one service) and the supervisor,
# the image of ../../Dockerfile on every node that runs a task.
#
#   docker stack deploy --resolve-image never -c deploy/swarm/etcnet.yml etcnet
#   SCENARIO=scenarios/ring10.toml AGENTS=10 docker stack deploy ... (or: docker service scale etcnet_agent=10)
#
# Each agent claims its id at its join (--id auto; docs/wire.md section 8); the task's slot
# (SLOT) is the id it would rather have, a hint only. The supervisor waits for the scenario's N
# agents, runs, writes /runs/$RUN_ID on the 'runs' volume of its node and exits; the router
# serves this one run and exits once the supervisor is gone; agents exit 0 at the end. A task
# that crashes is started again (restart_policy on-failure) and resumes from its checkpoint on
# the 'checkpoints' volume of its node (a local volume: another node starts it afresh).
# When the supervisor's task is complete: 'docker stack rm etcnet', then remove the volumes
# etcnet_runs and etcnet_checkpoints (copy the report first; docs/deployment.md).
# Variables (the environment of 'docker stack deploy'), with their defaults:
#   RUN_ID=swarm  SCENARIO=scenarios/paper.toml  AGENTS=6 (the scenario's N)  SCALE=1
#   RULE=predictor  INIT=relay  IMAGE=etcnet:latest
#   ROUTER_PUBLISH=7447 (the router's port on its node, for agents started elsewhere)
version: "3.8"

x-task: &task
  image: ${IMAGE:-etcnet:latest}

services:
  router:
    <<: *task
    command: ["etcnet", "router", "-l", "tcp/0.0.0.0:7447", "--exit-after-run", "${RUN_ID:-swarm}"]
    # its task's own address by DNS (dnsrr), no virtual IP: the routing mesh's IPVS is not there
    # on every host (measured here: "No route to host" through the VIP, the task's address fine),
    # and the sessions are long-lived TCP anyway. So the port is published on its node (host mode)
    ports:
      - {target: 7447, published: "${ROUTER_PUBLISH:-7447}", protocol: tcp, mode: host}
    deploy:
      replicas: 1
      endpoint_mode: dnsrr
      restart_policy: {condition: on-failure}

  agent:
    <<: *task
    command: ["etcnet", "agent", "${SCENARIO:-scenarios/paper.toml}", "--id", "auto", "--run", "${RUN_ID:-swarm}",
              "--rule", "${RULE:-predictor}", "--init", "${INIT:-relay}", "-e", "tcp/router:7447",
              "--checkpoint", "/checkpoints", "--resume"]
    environment:
      SLOT: "{{.Task.Slot}}"
    volumes:
      - checkpoints:/checkpoints
    deploy:
      replicas: ${AGENTS:-6}
      restart_policy: {condition: on-failure}

  supervisor:
    <<: *task
    # Swarm has no start order: the supervisor waits for the router up to 120 s (agents wait
    # for both as long as it takes)
    command: ["etcnet", "run", "${SCENARIO:-scenarios/paper.toml}", "--external", "--run-id", "${RUN_ID:-swarm}",
              "--rule", "${RULE:-predictor}", "--init", "${INIT:-relay}", "--scale", "${SCALE:-1}",
              "-e", "tcp/router:7447", "--router-timeout", "120", "--out", "/runs/${RUN_ID:-swarm}"]
    volumes:
      - runs:/runs
    deploy:
      restart_policy: {condition: none}

volumes:
  runs: {}
  checkpoints: {}
