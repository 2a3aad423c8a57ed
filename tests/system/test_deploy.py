"""``etcnet deploy k8s`` and deploy/k8s/: the Kubernetes manifests, checked without a cluster
(none runs here): they parse, pass the Kubernetes API schemas (kubernetes-validate, offline),
name one image, run id and router endpoint everywhere and agree with the scenario's N."""

import pytest
import yaml

from agent.__main__ import parse as parse_agent
from protocol.scenario import load
from supervisor.cli.main import parser as supervisor_parser
from supervisor.tools.kubernetes import PORT, ROUTER, SCENARIO_FILE
from tests.lib.runs import REPO, SCENARIOS, etcnet

K8S_VERSION = "1.30.0"  # Indexed Jobs are stable since 1.24


def _generate(*args: str) -> list[dict]:
    res = etcnet("deploy", "k8s", *args, timeout=60)
    assert res.returncode == 0, res.stderr
    return list(yaml.safe_load_all(res.stdout))


def _by_kind(docs: list[dict]) -> dict[tuple[str, str], dict]:
    return {(d["kind"], d["metadata"]["name"]): d for d in docs}


def _containers(docs):
    for d in docs:
        spec = d.get("spec", {}).get("template", {}).get("spec")
        for c in (spec or {}).get("containers", []):
            yield d, spec, c


@pytest.mark.parametrize("name,args", [
    ("paper", ["--run-id", "k8s"]),
    ("ring10", ["--run-id", "r10.a_b", "--image", "registry.example/etcnet:0.1", "--scale", "2",
                "--namespace", "etcnet", "--rule", "zero-input"]),
])
def test_manifests_agree_with_the_scenario_and_with_each_other(name, args, tmp_path, monkeypatch):
    import kubernetes_validate

    path = SCENARIOS / f"{name}.toml"
    sc = load(path)
    docs = _generate(str(path), *args)
    for d in docs:
        kubernetes_validate.validate(d, K8S_VERSION, strict=True)  # no unknown field either
    run_id = args[args.index("--run-id") + 1]
    image = args[args.index("--image") + 1] if "--image" in args else "etcnet:latest"
    objs = _by_kind(docs)
    assert set(objs) == {("ConfigMap", "etcnet-scenario"), ("PersistentVolumeClaim", "etcnet-runs"),
                         ("Service", ROUTER), ("Deployment", ROUTER), ("Job", "etcnet-supervisor"),
                         ("Job", "etcnet-agents")}
    assert {d["metadata"]["labels"]["etcnet/run"] for d in docs} == {run_id}
    assert {d["metadata"].get("namespace") for d in docs} == {
        args[args.index("--namespace") + 1] if "--namespace" in args else None}
    # the scenario travels whole: every pod reads the very file
    assert objs["ConfigMap", "etcnet-scenario"]["data"]["scenario.toml"] == path.read_text()
    assert {c["image"] for _, _, c in _containers(docs)} == {image}
    agents, sup = objs["Job", "etcnet-agents"], objs["Job", "etcnet-supervisor"]
    assert agents["spec"]["completionMode"] == "Indexed"
    assert agents["spec"]["parallelism"] == agents["spec"]["completions"] == sc.N
    # the router's Service selects the router's pods, on the port its command listens on
    svc, router = objs["Service", ROUTER], objs["Deployment", ROUTER]
    assert svc["spec"]["selector"] == router["spec"]["template"]["metadata"]["labels"]
    assert svc["spec"]["clusterIP"] == "None" and svc["spec"]["ports"][0]["port"] == PORT
    (rc,) = router["spec"]["template"]["spec"]["containers"]
    assert rc["command"][:4] == ["etcnet", "router", "-l", f"tcp/0.0.0.0:{PORT}"]
    # the agents' and the supervisor's commands, read by their own parsers
    monkeypatch.setenv("JOB_COMPLETION_INDEX", "0")
    (ac,) = agents["spec"]["template"]["spec"]["containers"]
    local = [str(path) if a == SCENARIO_FILE else a for a in ac["command"][2:]]
    _conf, asc, opts = parse_agent(local)
    assert opts.run == run_id and asc.N == sc.N and opts.wish.want == 1 and not opts.wish.exact
    assert ac["command"][ac["command"].index("-e") + 1] == f"tcp/{ROUTER}:{PORT}"
    (scmd,) = [c["command"] for c in sup["spec"]["template"]["spec"]["containers"]]
    a = supervisor_parser("run")[0].parse_args(scmd[1:])
    assert a.external and a.run_id == run_id and a.connect == [f"tcp/{ROUTER}:{PORT}"]
    assert a.scenario == SCENARIO_FILE and a.rule == asc.trigger.rule == _rule(args, sc)
    assert a.out == f"/runs/{run_id}" and sup["spec"]["backoffLimit"] == 0
    for d, spec, c in _containers(docs):
        mounts = {m["name"] for m in c.get("volumeMounts", [])}
        assert mounts <= {v["name"] for v in spec.get("volumes", [])}, d["metadata"]["name"]


def _rule(args, sc):
    return args[args.index("--rule") + 1] if "--rule" in args else sc.trigger.rule


def test_the_checked_in_manifests_are_the_generators_for_the_paper():
    res = etcnet("deploy", "k8s", "scenarios/paper.toml", timeout=60)
    assert res.returncode == 0, res.stderr
    assert (REPO / "deploy" / "k8s" / "etcnet.yaml").read_text() == res.stdout


def test_a_schema_violation_is_caught_by_the_check():
    import kubernetes_validate

    job = _by_kind(_generate(str(SCENARIOS / "paper.toml")))["Job", "etcnet-agents"]
    job["spec"]["paralelism"] = 6  # a typo Kubernetes would refuse
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(job, K8S_VERSION, strict=True)


def test_another_n_than_the_scenarios_is_refused_in_one_line():
    res = etcnet("deploy", "k8s", str(SCENARIOS / "paper.toml"), "--agents", "10", timeout=60)
    err = res.stderr.strip()
    assert res.returncode == 2 and "\n" not in err and res.stdout == ""
    assert "--agents: the scenario" in err and "has 6 agents, found 10" in err, err
