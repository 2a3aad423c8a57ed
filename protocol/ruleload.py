"""Finding a rule by the name a scenario gives it, and what identifies its code.

``[trigger] rule`` is a built-in name (protocol/rules.py), ``"package.module:Name"``, or the
name of an entry point of the group ``etcnet.rules`` (an installed package's rules). A
module is looked for first in the scenario file's folder, then in the current directory,
then on Python's own path (installed packages, ``PYTHONPATH``); each module is imported once
per process, under its name. docs/rules.md says how an agent on another host finds it.

A user rule's identity is ``module:qualname`` and the SHA-256 of the file that defines it:
both join the scenario's fingerprint (protocol/fingerprint.py), so agents whose rule code
differs are refused at the handshake.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.machinery
import importlib.metadata
import importlib.util
import inspect
import os
import sys
from pathlib import Path
from typing import Any, Mapping

from protocol.errors import ScenarioError
from protocol.rules import BUILTIN, RULES, Rule

GROUP = "etcnet.rules"
FIELD = "trigger.rule"
# hex digits of a rule's source hash kept in reports (the fingerprint takes them all)
SHORT = 12

# spec -> class, once resolved in this process (a module is imported once anyway)
_CLASSES: dict[str, type[Rule]] = {}
# class -> SHA-256 hex of its source file, read when the class was first resolved
_SOURCES: dict[type, str] = {}


def bind(spec: str, params: Mapping[str, Any], folder: str | None = None) -> Rule:
    """The rule object ``spec`` names, bound to ``params``; one-line ScenarioError else."""
    rule = rule_class(spec, folder).bind(params)
    rule.check_contract()
    return rule


def rule_class(spec: str, folder: str | None = None) -> type[Rule]:
    """The class of a built-in name, ``module:Name`` or entry-point name."""
    if spec in BUILTIN:
        return BUILTIN[spec]
    if spec not in _CLASSES:
        cls = _from_module(spec, folder) if ":" in spec else _from_entry_point(spec)
        if not (isinstance(cls, type) and issubclass(cls, Rule)):
            raise ScenarioError(FIELD, "a subclass of protocol.rules.Rule", f"{spec} = {cls!r}")
        _SOURCES[cls] = _source_hash(cls)
        _CLASSES[spec] = cls
    return _CLASSES[spec]


def register(cls: type[Rule]) -> str:
    """A rule class defined in this process (a notebook's): the spec that names it here."""
    if not (isinstance(cls, type) and issubclass(cls, Rule)):
        raise ScenarioError(FIELD, "a subclass of protocol.rules.Rule", repr(cls))
    for name, builtin in BUILTIN.items():
        if cls is builtin:
            return name
    spec = f"{cls.__module__}:{cls.__qualname__}"
    _CLASSES[spec] = cls
    _SOURCES.setdefault(cls, _source_hash(cls))
    return spec


def importable(spec: str) -> bool:
    """Whether another process can find ``spec`` by name (a class defined in ``__main__``,
    a notebook's, cannot)."""
    cls = _CLASSES.get(spec)
    return cls is None or cls.__module__ != "__main__"


def identity(spec: str, folder: str | None = None) -> dict[str, str | None]:
    """What names a rule's code: ``{"rule": name or module:qualname, "source": sha256}``
    (``source`` None for a built-in: it is etcnet's own code)."""
    cls = rule_class(spec, folder)
    if spec in BUILTIN:
        return {"rule": spec, "source": None}
    return {"rule": f"{cls.__module__}:{cls.__qualname__}", "source": _SOURCES[cls]}


def module_origin(spec: str) -> Path | None:
    """The file or package folder of a user rule's top-level module, if it is one."""
    if spec in BUILTIN:
        return None
    top = rule_class(spec).__module__.partition(".")[0]
    module = sys.modules.get(top)
    path = getattr(module, "__file__", None)
    if path is None:
        return None
    path = Path(path)
    return path.parent if path.name == "__init__.py" else path


# ---- finding the class ----------------------------------------------------------------------
def _from_module(spec: str, folder: str | None) -> Any:
    module_name, _, attr = spec.partition(":")
    dotted = [*module_name.split("."), *attr.split(".")]
    if not attr or not all(part.isidentifier() for part in dotted):
        raise ScenarioError(FIELD, "'package.module:Name' with Python identifiers", repr(spec))
    try:
        obj = _import(module_name, folder)
    except Exception as exc:  # noqa: BLE001  (the user's module: any error at import, named)
        raise ScenarioError(FIELD, f"a module {module_name!r} that imports (looked for in the "
                            f"scenario's folder, the current directory, then PYTHONPATH)",
                            _one_line(exc)) from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ScenarioError(FIELD, f"a rule class {attr!r} in module {module_name!r}", "none")
        obj = getattr(obj, part)
    return obj


def _import(name: str, folder: str | None):
    top = name.partition(".")[0]
    if top not in sys.modules:
        places = [p for p in (folder, os.getcwd()) if p]
        spec = importlib.machinery.PathFinder.find_spec(top, places)
        if spec is not None and spec.loader is not None:
            module = importlib.util.module_from_spec(spec)
            sys.modules[top] = module
            try:
                spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[top]
                raise
    return importlib.import_module(name)


def _from_entry_point(name: str) -> Any:
    found = [ep for ep in importlib.metadata.entry_points(group=GROUP) if ep.name == name]
    if not found:
        installed = sorted(ep.name for ep in importlib.metadata.entry_points(group=GROUP))
        raise ScenarioError(FIELD, f"a built-in rule {list(RULES)}, 'package.module:Name' or a rule "
                            f"installed under the entry points {GROUP!r} "
                            f"({installed or 'none installed'})", repr(name))
    try:
        return found[0].load()
    except Exception as exc:  # noqa: BLE001
        raise ScenarioError(FIELD, f"an entry point {name!r} = {found[0].value!r} that imports",
                            _one_line(exc)) from None


def _source_hash(cls: type) -> str:
    """SHA-256 of the file that defines ``cls`` (its class source when no file holds it)."""
    module = sys.modules.get(cls.__module__)
    path = getattr(module, "__file__", None)
    if path is not None and Path(path).is_file():
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    try:
        text = inspect.getsource(cls)
    except (OSError, TypeError):
        text = f"{cls.__module__}:{cls.__qualname__}"  # no source at all: its name only
    return hashlib.sha256(text.encode()).hexdigest()


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")
