"""Credentials of a secure deployment: one user per agent and one for the supervisor.

A folder holds ``users.txt`` (the router's ``user:password`` dictionary) and one
``<user>.cred`` file per user to hand to that process; everything is readable by the
owner only. Copy ``agent<i>.cred`` to the host of agent i and nothing else.
"""

from __future__ import annotations

import os
import secrets
from dataclasses import dataclass
from pathlib import Path

from transport.settings import (SUPERVISOR_USER, agent_user, client_credentials, parse_credentials,
                                router_security)

DICTIONARY = "users.txt"


@dataclass(frozen=True)
class Secrets:
    """Where the credentials of ``N`` agents and the supervisor are."""

    folder: Path
    N: int

    @property
    def dictionary(self) -> Path:
        return self.folder / DICTIONARY

    def cred(self, user: str) -> Path:
        return self.folder / f"{user}.cred"

    def router_settings(self) -> list[tuple[str, str]]:
        """A router that authenticates with this dictionary and applies the access control."""
        return router_security(str(self.dictionary.resolve()), self.N)

    def client_settings(self, user: str) -> list[tuple[str, str]]:
        return client_credentials(*read_credentials(self.cred(user)))


def _write_private(path: Path, text: str) -> None:
    # owner-only from the first byte, and whole or absent for a reader (rename)
    tmp = path.with_name(f".{path.name}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def make_secrets(folder: Path, N: int) -> Secrets:
    """Create random credentials in ``folder``, or reuse the ones already there."""
    if (folder / DICTIONARY).exists():
        found = load_secrets(folder)
        if found.N != N:
            raise ValueError(f"{folder / DICTIONARY}: expected users for {N} agents, found {found.N}")
        return found
    folder.mkdir(parents=True, exist_ok=True)
    folder.chmod(0o700)
    made = Secrets(folder, N)
    users = [agent_user(i) for i in range(1, N + 1)] + [SUPERVISOR_USER]
    lines = [f"{u}:{secrets.token_urlsafe(18)}" for u in users]
    for user, line in zip(users, lines):
        _write_private(made.cred(user), line + "\n")
    # the dictionary last: where it exists, every credentials file does
    _write_private(made.dictionary, "\n".join(lines) + "\n")
    return made


def load_secrets(folder: Path) -> Secrets:
    """The credentials folder made by :func:`make_secrets`; ValueError says what is wrong."""
    path = folder / DICTIONARY
    if not path.exists():
        raise ValueError(f"--secure: expected a folder with {DICTIONARY}, found none in {folder}")
    users = [parse_credentials(line, str(path))[0] for line in path.read_text().splitlines()
             if line.strip()]
    N = sum(1 for u in users if u.startswith("agent"))
    expected = {agent_user(i) for i in range(1, N + 1)} | {SUPERVISOR_USER}
    if set(users) != expected:
        raise ValueError(f"{path}: expected users {sorted(expected)}, found {sorted(users)}")
    return Secrets(folder, N)


def read_credentials(path: Path) -> tuple[str, str]:
    return parse_credentials(path.read_text(), str(path))
