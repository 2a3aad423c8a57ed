"""``etcnet deploy k8s SCENARIO``: the Kubernetes manifests of one run on standard output
(supervisor/tools/kubernetes.py); ``kubectl apply -f -`` takes them as they are."""

from __future__ import annotations

import argparse
import re

from supervisor.cli.choices import add_scenario_choices
from transport.flags import integer, number, run_id

ENGINES = ("k8s",)
# Kubernetes' rule for a namespace's name (an RFC 1123 label); kubectl would refuse it later
LABEL = re.compile(r"[a-z0-9]([-a-z0-9]{0,61}[a-z0-9])?")


def namespace(text: str) -> str:
    """An argparse type: a Kubernetes namespace name."""
    if not LABEL.fullmatch(text):
        raise argparse.ArgumentTypeError(
            f"expected an RFC 1123 label (1-63 of a-z, 0-9 and '-', starting and ending with a "
            f"letter or digit), found {text!r}")
    return text


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("engine", choices=ENGINES, help="k8s: Kubernetes (Swarm and Compose: deploy/swarm/, "
                   "docker-compose.yml)")
    p.add_argument("scenario", help="the scenario file; it travels in the manifests (a ConfigMap)")
    p.add_argument("--agents", type=integer(1), metavar="N",
                   help="agent pods (default: the scenario's N; any other N is refused)")
    p.add_argument("--run-id", type=run_id, default="k8s", help="the run id (default k8s)")
    p.add_argument("--image", default="etcnet:latest", help="the etcnet image every pod runs")
    p.add_argument("--scale", type=number(above=0), help="sim seconds per wall second "
                   "(default: run.scale)")
    p.add_argument("--namespace", type=namespace, help="the namespace of every object "
                   "(default: kubectl's)")
    add_scenario_choices(p)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from supervisor.scenarios import scenario_from_args
    from supervisor.tools.kubernetes import K8sRun, manifests, to_yaml

    sc = scenario_from_args(args.scenario, args.rule, args.init, False)
    if args.agents is not None and args.agents != sc.N:
        raise ValueError(f"--agents: the scenario {args.scenario} has {sc.N} agents, found "
                         f"{args.agents} (the supervisor waits for exactly N)")
    r = K8sRun(Path(args.scenario).read_text(), sc.N, args.run_id, args.image,
               args.scale or sc.run.scale, sc.trigger.spec, sc.init, args.namespace)
    header = (f"etcnet run {args.run_id} on Kubernetes: {sc.name}, N = {sc.N} agents, image "
              f"{args.image}\n(etcnet deploy k8s {args.scenario} --run-id {args.run_id} --image "
              f"{args.image}; docs/deployment.md)")
    print(to_yaml(manifests(r), header), end="")
    return 0
