"""The house rules a reader of the code relies on, kept by a test: no import cycle, the layers,
a pure protocol/, names that say one thing, a repo that stands on its own."""

from __future__ import annotations

import ast
import subprocess
from collections import defaultdict
from pathlib import Path

import pytest

from tests.lib.runs import REPO

PACKAGES = ("protocol", "transport", "agent", "supervisor", "devkit")
# on top: import etcnet (the API, over protocol/ and supervisor/) and the example rules (user
# code written against protocol/rules.py); nothing of the project imports either
ON_TOP = ("etcnet", "examples")
# what protocol/ must never use: the network, the command line, the scheduler. Files it may
# read: the scenario file (protocol/scenario.py) and what it names, a rule's module, imported
# and hashed (protocol/ruleload.py): the run's own input, the same on every host
IMPURE = ("zenoh", "argparse", "sched", "socket", "subprocess")


def modules() -> dict[str, Path]:
    """Every module of the project's packages (and bench/, tests/lib/), by dotted name."""
    found = {}
    for top in (*PACKAGES, *ON_TOP, "bench", "tests/lib"):
        for path in sorted((REPO / top).rglob("*.py")):
            rel = path.relative_to(REPO).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            found[".".join(parts)] = path
    return found


def imports(path: Path) -> list[tuple[str, int]]:
    """``(module, line)`` of every import in the file, at any depth (function-level imports and
    ``TYPE_CHECKING`` blocks included: they are dependencies all the same)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.module, node.lineno))
            out += [(f"{node.module}.{a.name}", node.lineno) for a in node.names]
    return out


def graph() -> dict[str, set[str]]:
    mods = modules()
    g: dict[str, set[str]] = defaultdict(set)
    for name, path in mods.items():
        for target, _ in imports(path):
            # "from a.b import c" names module a.b.c if it exists, else module a.b
            while target and target not in mods:
                target = target.rpartition(".")[0]
            if target and target != name:
                g[name].add(target)
    return g


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(g.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(set(g) | {w for ws in g.values() for w in ws}):
        if v not in index:
            visit(v)
    return found


def test_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_among_the_project_modules():
    assert cycles(graph()) == []


def test_protocol_is_pure():
    bad = [f"{path.relative_to(REPO)}:{line} imports {name}"
           for mod, path in modules().items() if mod.split(".")[0] == "protocol"
           for name, line in imports(path) if name.split(".")[0] in IMPURE]
    # scheduling through os as well (os.sched_setscheduler and friends)
    bad += [f"{path.relative_to(REPO)} calls os.sched_*"
            for mod, path in modules().items() if mod.split(".")[0] == "protocol"
            if "os.sched_" in path.read_text()]
    assert bad == []


@pytest.mark.parametrize("a, b", [("agent", "supervisor"), ("supervisor", "agent"),
                                  ("protocol", "transport"), ("protocol", "agent"),
                                  ("protocol", "supervisor"), ("transport", "agent"),
                                  ("transport", "supervisor")])
def test_layers_import_only_downwards(a, b):
    g = graph()
    wrong = sorted(f"{m} -> {t}" for m, ts in g.items() if m.split(".")[0] == a
                   for t in ts if t.split(".")[0] == b)
    assert wrong == []


@pytest.mark.parametrize("top", ON_TOP)
def test_nothing_of_the_project_imports_the_api_or_the_examples(top):
    g = graph()
    wrong = sorted(f"{m} -> {t}" for m, ts in g.items() if m.split(".")[0] != top
                   for t in ts if t.split(".")[0] == top)
    assert wrong == []


def test_the_api_and_the_examples_stand_on_protocol_and_supervisor_only():
    g = graph()
    allowed = {"etcnet": ("etcnet", "protocol", "supervisor"), "examples": ("examples", "protocol")}
    wrong = sorted(f"{m} -> {t}" for m, ts in g.items() if m.split(".")[0] in allowed
                   for t in ts if t.split(".")[0] not in allowed[m.split(".")[0]])
    assert wrong == []


def test_shipped_packages_and_benches_never_import_the_tests():
    g = graph()
    wrong = sorted(f"{m} -> {t}" for m, ts in g.items() if not m.startswith("tests.")
                   for t in ts if t.startswith("tests"))
    assert wrong == []


def test_no_two_modules_share_a_name():
    by_name: dict[str, list[str]] = defaultdict(list)
    for mod in modules():
        leaf = mod.rpartition(".")[2]
        if leaf not in PACKAGES + ON_TOP + ("__main__", "bench", "lib") and not (REPO / mod.replace(".", "/")).is_dir():
            by_name[leaf].append(mod)
    assert {k: v for k, v in by_name.items() if len(v) > 1} == {}


def _tracked_text() -> dict[str, str]:
    files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split()
    out = {}
    for f in files:
        path = REPO / f
        if path.suffix in (".png", ".mcap") or not path.is_file():
            continue
        try:
            out[f] = path.read_text()
        except UnicodeDecodeError:
            continue
    return out


def test_the_repo_cites_no_file_outside_it():
    outside = ("DESIGN" + ".md", "ZENOH" + "-NOTES")  # spelled apart: this file is in the repo
    bad = [f for f, text in _tracked_text().items() if any(o in text for o in outside)]
    assert bad == []


def test_the_readme_is_for_users():
    readme = (REPO / "README.md").read_text().splitlines()
    assert len(readme) <= 300
    design = (REPO / "docs" / "design.md").read_text()
    for n, title in enumerate(("Model and gain design", "What an agent holds",
                               "Sampled-data semantics", "Initialising the predictor",
                               "Trigger rules", "The wire", "Phases of a run",
                               "Zenoh facts the code relies on"), 1):
        assert f"## {n}. {title}" in design
