"""Kubernetes manifests of one run (``etcnet deploy k8s``), every parameter in one place.

A router (a Deployment and a headless Service: its pod's address, no proxy in the way of the
long-lived sessions), the supervisor (a Job that runs once), the agents (an Indexed Job,
``parallelism = completions = N``: pod k gets ``JOB_COMPLETION_INDEX`` k, the id ``k + 1`` it
would rather have; ids are claimed at the join, docs/wire.md section 8), the scenario as a
ConfigMap (every process reads the same bytes: the run's hash check needs it) and a volume
claim for the run folder. An agent's container restarted in its pod (``restartPolicy:
OnFailure``) finds its checkpoint in the pod's ``emptyDir`` and resumes (``--resume``).

One run per namespace: the objects' names are fixed, the run id is a label and a flag.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

PORT = 7447
ROUTER = "etcnet-router"
SCENARIO_FILE = "/scenario/scenario.toml"
UID = 10001  # the image's user (Dockerfile)


@dataclass(frozen=True)
class K8sRun:
    """What ``etcnet deploy k8s`` was told."""

    scenario_text: str
    N: int
    run_id: str
    image: str = "etcnet:latest"
    scale: float = 1.0
    rule: str = "predictor"
    init: str = "relay"
    namespace: str | None = None

    @property
    def endpoint(self) -> str:
        return f"tcp/{ROUTER}:{PORT}"


def manifests(r: K8sRun) -> list[dict[str, Any]]:
    """Every object of the run, in the order ``kubectl apply`` should create them."""
    return [_scenario(r), _runs_claim(r), _router_service(r), _router(r), _supervisor(r),
            _agents(r)]


def to_yaml(docs: list[dict[str, Any]], header: str = "") -> str:
    """The documents as one YAML stream (strings double-quoted: JSON's own syntax, valid YAML)."""
    out = [f"# {line}" if line else "#" for line in header.splitlines()]
    for doc in docs:
        out.append("---")
        out += _block(doc, 0)
    return "\n".join(out) + "\n"


def _block(value: Any, indent: int) -> list[str]:
    pad = " " * indent
    if isinstance(value, dict):
        lines = []
        for k, v in value.items():
            if isinstance(v, (dict, list)) and v:
                lines.append(f"{pad}{k}:")
                lines += _block(v, indent + 2)
            elif isinstance(v, str) and "\n" in v:
                # a file as a block scalar, its lines as they are (``|2``: indented by 2)
                chomp = "-" if not v.endswith("\n") else "+" if v.endswith("\n\n") else ""
                lines.append(f"{pad}{k}: |2{chomp}")
                lines += [f"{pad}  {line}" if line else "" for line in v.split("\n")[:None if chomp == "-" else -1]]
            else:
                lines.append(f"{pad}{k}: {json.dumps(v)}")
        return lines
    lines = []
    for item in value:
        inner = _block(item, indent + 2) if isinstance(item, (dict, list)) and item else \
            [f"{pad}  {json.dumps(item)}"]
        lines.append(f"{pad}- {inner[0].lstrip()}")
        lines += inner[1:]
    return lines


def _meta(r: K8sRun, name: str, component: str) -> dict:
    meta: dict[str, Any] = {"name": name, "labels": _labels(r, component)}
    if r.namespace:
        meta["namespace"] = r.namespace
    return meta


def _labels(r: K8sRun, component: str) -> dict:
    # a label value allows A-Z a-z 0-9 - _ . (63 at most): a run id is such a string
    return {"app.kubernetes.io/name": "etcnet", "app.kubernetes.io/component": component,
            "etcnet/run": r.run_id}


def _scenario(r: K8sRun) -> dict:
    return {"apiVersion": "v1", "kind": "ConfigMap", "metadata": _meta(r, "etcnet-scenario", "scenario"),
            "data": {"scenario.toml": r.scenario_text}}


def _runs_claim(r: K8sRun) -> dict:
    return {"apiVersion": "v1", "kind": "PersistentVolumeClaim",
            "metadata": _meta(r, "etcnet-runs", "supervisor"),
            "spec": {"accessModes": ["ReadWriteOnce"], "resources": {"requests": {"storage": "1Gi"}}}}


def _router_service(r: K8sRun) -> dict:
    return {"apiVersion": "v1", "kind": "Service", "metadata": _meta(r, ROUTER, "router"),
            "spec": {"clusterIP": "None", "selector": _labels(r, "router"),
                     "ports": [{"name": "zenoh", "port": PORT, "targetPort": PORT, "protocol": "TCP"}]}}


def _container(r: K8sRun, name: str, command: list[str], **extra: Any) -> dict:
    return {"name": name, "image": r.image, "imagePullPolicy": "IfNotPresent",
            "command": command, **extra}


def _pod(r: K8sRun, component: str, containers: list[dict], restart: str,
         volumes: list[dict]) -> dict:
    spec: dict[str, Any] = {"restartPolicy": restart,
                            "securityContext": {"runAsUser": UID, "runAsGroup": UID, "fsGroup": UID},
                            "containers": containers}
    if volumes:
        spec["volumes"] = volumes
    return {"metadata": {"labels": _labels(r, component)}, "spec": spec}


def _scenario_volume() -> tuple[dict, dict]:
    return ({"name": "scenario", "configMap": {"name": "etcnet-scenario"}},
            {"name": "scenario", "mountPath": "/scenario", "readOnly": True})


def _router(r: K8sRun) -> dict:
    c = _container(r, "router", ["etcnet", "router", "-l", f"tcp/0.0.0.0:{PORT}"],
                   ports=[{"name": "zenoh", "containerPort": PORT}],
                   readinessProbe={"tcpSocket": {"port": PORT}, "periodSeconds": 1})
    return {"apiVersion": "apps/v1", "kind": "Deployment", "metadata": _meta(r, ROUTER, "router"),
            "spec": {"replicas": 1, "selector": {"matchLabels": _labels(r, "router")},
                     "template": _pod(r, "router", [c], "Always", [])}}


def _supervisor(r: K8sRun) -> dict:
    vol, mount = _scenario_volume()
    c = _container(r, "supervisor", [
        "etcnet", "run", SCENARIO_FILE, "--external", "--run-id", r.run_id, "--rule", r.rule,
        "--init", r.init, "--scale", f"{r.scale:g}", "-e", r.endpoint, "--router-timeout", "120",
        "--out", f"/runs/{r.run_id}"],
        volumeMounts=[mount, {"name": "runs", "mountPath": "/runs"}])
    runs = {"name": "runs", "persistentVolumeClaim": {"claimName": "etcnet-runs"}}
    return {"apiVersion": "batch/v1", "kind": "Job", "metadata": _meta(r, "etcnet-supervisor", "supervisor"),
            "spec": {"backoffLimit": 0,  # a run has one supervisor: never a second attempt
                     "template": _pod(r, "supervisor", [c], "Never", [vol, runs])}}


def _agents(r: K8sRun) -> dict:
    vol, mount = _scenario_volume()
    c = _container(r, "agent", [
        "etcnet", "agent", SCENARIO_FILE, "--id", "auto", "--run", r.run_id, "--rule", r.rule,
        "--init", r.init, "-e", r.endpoint, "--checkpoint", "/checkpoints", "--resume"],
        volumeMounts=[mount, {"name": "checkpoints", "mountPath": "/checkpoints"}])
    return {"apiVersion": "batch/v1", "kind": "Job", "metadata": _meta(r, "etcnet-agents", "agent"),
            "spec": {"completionMode": "Indexed", "completions": r.N, "parallelism": r.N,
                     # a crashed container is restarted in its pod (its checkpoint is there)
                     "backoffLimit": 3 * r.N,
                     "template": _pod(r, "agent", [c], "OnFailure",
                                      [vol, {"name": "checkpoints", "emptyDir": {}}])}}
