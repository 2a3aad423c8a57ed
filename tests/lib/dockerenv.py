"""Docker for the compose tests: a daemon (our own when none runs), the images, compose projects.

The daemon this starts is stopped by its PID in :meth:`Docker.close`. The images are kept by
tag for the next run on the same machine: the local base (``docker/local-base.sh``, about a
minute of debootstrap) and the etcnet image, whose dependency layer is reused while
``pyproject.toml`` is unchanged; an older etcnet image that a rebuild replaced is removed.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

from tests.lib.runs import REPO, wait_for

BASE_TAG = "etcnet-base:bookworm"
IMAGE = "etcnet-ci:latest"
# host processes that Docker or a container of ours runs (the image's venv is /venv)
DOCKER_COMMS = {"dockerd", "containerd", "containerd-shim", "containerd-shim-runc-v2",
                "docker-proxy", "runc"}


class DockerUnavailable(Exception):
    """Docker cannot run here; the message says why (a test skips with it)."""


def docker(*args: str, timeout: float = 120, check: bool = True) -> str:
    """``docker ARGS``, its standard output stripped; a failure raises with its standard error."""
    done = subprocess.run(["docker", *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "DOCKER_BUILDKIT": "0"})
    if check and done.returncode != 0:
        raise RuntimeError(f"docker {' '.join(args)}: exit {done.returncode}: {done.stderr[-2000:]}")
    return done.stdout.strip()


def exit_code(container: str, timeout: float) -> int:
    """Exit code of ``container`` once it has run and exited.

    ``docker wait`` alone returns 0 at once for a container that is created and not yet
    started (measured on this engine: "not running" is its condition); a Swarm task's container
    is listed from its creation, so the wait starts once the container has started.
    """
    deadline = time.monotonic() + timeout
    wait_for(lambda: docker("inspect", "-f", "{{.State.StartedAt}}", container)
             != "0001-01-01T00:00:00Z", timeout, f"container {container} to start", poll=0.1)
    return int(docker("wait", container, timeout=max(1.0, deadline - time.monotonic())))


def docker_processes() -> set[tuple[int, str]]:
    """(pid, command) of every process of Docker's or of one of our containers on this host."""
    found = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            comm = (proc / "comm").read_text().strip()
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            # a container's etcnet process shows its title (transport/title.py), not /venv/bin
            contained = "/docker/" in (proc / "cgroup").read_text()
        except OSError:
            continue  # gone meanwhile
        if comm in DOCKER_COMMS or cmd.startswith("/venv/bin/") or contained:
            found.add((int(proc.name), cmd.strip() or comm))
    return found


class Docker:
    """A reachable Docker engine and a compose command, or :class:`DockerUnavailable`."""

    def __init__(self, logs: Path) -> None:
        self.logs = logs
        self.daemon: subprocess.Popen | None = None
        self.compose: list[str] = []
        self.timings: dict[str, float] = {}

    def start(self) -> None:
        if os.geteuid() != 0:
            raise DockerUnavailable("not root: starting dockerd and debootstrap need root")
        if shutil.which("docker") is None:
            raise DockerUnavailable("docker is not installed (apt-get install docker.io)")
        if not self._ping():
            self._start_daemon()
        self.compose = self._compose_command()

    def _ping(self) -> bool:
        return subprocess.run(["docker", "version"], capture_output=True, timeout=30).returncode == 0

    def _start_daemon(self) -> None:
        if shutil.which("dockerd") is None:
            raise DockerUnavailable("no Docker daemon runs and dockerd is not installed "
                                    "(apt-get install docker.io)")
        log_path = self.logs / "dockerd.log"
        log = log_path.open("wb")
        # the default storage and socket: the images cached by tag are there for the next run
        self.daemon = subprocess.Popen(["dockerd"], stdout=log, stderr=subprocess.STDOUT,
                                       stdin=subprocess.DEVNULL, start_new_session=True)
        log.close()
        # dockerd says when its API listens; an exit first (no cgroups, no kernel support) says why
        wait_for(lambda: self.daemon.poll() is not None or "API listen on" in log_path.read_text(),
                 120, "dockerd's 'API listen on' line", poll=0.05)
        if self.daemon.poll() is not None:
            tail = log_path.read_text().strip().splitlines()[-3:]
            self.daemon = None
            raise DockerUnavailable("dockerd could not start: " + " | ".join(tail))

    def _compose_command(self) -> list[str]:
        # Compose v2 (the docker CLI plugin) where it is installed, else Compose 1.29 (Debian's)
        for cmd in (["docker", "compose"], ["docker-compose"]):
            if shutil.which(cmd[0]) and subprocess.run(
                    [*cmd, "version"], capture_output=True, timeout=60).returncode == 0:
                return cmd
        raise DockerUnavailable("neither 'docker compose' nor docker-compose is installed "
                                "(apt-get install docker-compose)")

    def build(self) -> None:
        """The local base once per machine, then the etcnet image on it."""
        began = time.monotonic()
        if not docker("images", "-q", BASE_TAG):
            if shutil.which("debootstrap") is None:
                raise DockerUnavailable("debootstrap is not installed (apt-get install debootstrap)")
            done = subprocess.run(["bash", str(REPO / "docker" / "local-base.sh"), BASE_TAG],
                                  capture_output=True, text=True, timeout=900)
            assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
        self.timings["base"] = time.monotonic() - began
        began = time.monotonic()
        old = docker("images", "-q", IMAGE)
        docker("build", "-q", "-t", IMAGE, "--build-arg", f"BASE={BASE_TAG}", str(REPO), timeout=900)
        new = docker("images", "-q", IMAGE)
        if old and old != new:
            docker("rmi", old, check=False)  # the image this build replaced
        self.timings["image"] = time.monotonic() - began

    def state(self) -> dict[str, set[str]]:
        """Containers, volumes and networks of the engine (what a test must leave as it found)."""
        return {what: set(docker(what, "ls", "-a", "-q").split()) if what == "container"
                else set(docker(what, "ls", "-q").split()) for what in ("container", "volume", "network")}

    def close(self) -> None:
        """Stop the daemon we started, by its PID: SIGTERM (it stops its containerd), then SIGKILL."""
        if self.daemon is None:
            return
        self.daemon.send_signal(signal.SIGTERM)
        try:
            self.daemon.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(self.daemon.pid, signal.SIGKILL)
            self.daemon.wait(timeout=30)
        self.daemon = None


class Project:
    """One ``docker-compose.yml`` project of the test, named apart from a user's."""

    def __init__(self, env: Docker, name: str, variables: dict[str, str]) -> None:
        self.env, self.name = env, name
        self.vars = {"IMAGE": IMAGE, "BASE": BASE_TAG, "ROUTER_PUBLISH": "127.0.0.1:0", **variables}

    def compose(self, *args: str, timeout: float = 180) -> str:
        cmd = [*self.env.compose, "-p", self.name, "-f", str(REPO / "docker-compose.yml"),
               "--project-directory", str(REPO), *args]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO,
                              env={**os.environ, **self.vars})
        assert done.returncode == 0, f"{' '.join(cmd)}: exit {done.returncode}: {done.stderr[-3000:]}"
        return done.stdout

    def up(self, *args: str) -> None:
        """``up -d`` (``args``: e.g. ``--scale agent=10``)."""
        self.compose("up", "-d", "--no-build", *args)

    def containers(self, service: str | None = None) -> list[str]:
        filters = ["--filter", f"label=com.docker.compose.project={self.name}"]
        if service:
            filters += ["--filter", f"label=com.docker.compose.service={service}"]
        return docker("ps", "-a", "-q", *filters).split()

    def inspect(self, container: str) -> dict:
        return json.loads(docker("inspect", container))[0]

    def holder(self, agent: int) -> str:
        """The agent container that was granted id ``agent`` (its log says so)."""
        said = f"etcnet agent {agent}: id {agent} granted"
        (found,) = [c for c in self.containers("agent") if said in docker("logs", c)]
        return found

    def volume(self, name: str) -> Path:
        """Where the project's volume ``name`` lies on this host."""
        return Path(docker("volume", "inspect", "-f", "{{.Mountpoint}}", f"{self.name}_{name}"))

    def logs(self) -> str:
        return self.compose("logs", "--no-color")

    def down(self) -> None:
        self.compose("down", "-v", "--remove-orphans")


class Swarm:
    """A single-node swarm on the engine for one test: ``docker swarm init``, and on
    :meth:`close` every stack removed, ``docker swarm leave --force`` and the bridge the swarm
    made (``docker_gwbridge``) removed, so that the engine is as it was found."""

    def __init__(self, env: Docker) -> None:
        self.env = env
        self.networks = set(docker("network", "ls", "-q", "--filter", "name=docker_gwbridge").split())

    def start(self) -> None:
        if docker("info", "--format", "{{.Swarm.LocalNodeState}}") != "inactive":
            raise DockerUnavailable("this engine is already in a swarm (not ours to leave)")
        docker("swarm", "init", "--advertise-addr", "127.0.0.1")

    def close(self) -> None:
        docker("swarm", "leave", "--force", check=False)
        if not self.networks:
            docker("network", "rm", "docker_gwbridge", check=False)


class Stack:
    """One ``docker stack deploy`` of a stack file, named apart from a user's."""

    def __init__(self, name: str, stack_file: Path, variables: dict[str, str]) -> None:
        self.name, self.file = name, stack_file
        self.vars = {"IMAGE": IMAGE, **variables}

    def deploy(self) -> None:
        done = subprocess.run(["docker", "stack", "deploy", "--resolve-image", "never", "-c",
                               str(self.file), self.name], capture_output=True, text=True,
                              timeout=180, env={**os.environ, **self.vars})
        assert done.returncode == 0, done.stderr[-3000:]

    def containers(self, service: str | None = None) -> list[str]:
        label = (f"com.docker.swarm.service.name={self.name}_{service}" if service
                 else f"com.docker.stack.namespace={self.name}")
        return docker("ps", "-a", "-q", "--filter", f"label={label}").split()

    def volume(self, name: str) -> Path:
        return Path(docker("volume", "inspect", "-f", "{{.Mountpoint}}", f"{self.name}_{name}"))

    def logs(self, service: str) -> str:
        return docker("service", "logs", "--raw", f"{self.name}_{service}", check=False)

    def remove(self) -> None:
        """``docker stack rm``, then wait for its containers and network to go, and remove the
        volumes the stack made (``stack rm`` keeps them)."""
        docker("stack", "rm", self.name, check=False)
        wait_for(lambda: not self.containers() and not docker(
            "network", "ls", "-q", "--filter", f"label=com.docker.stack.namespace={self.name}"),
            120, f"stack {self.name}'s containers and network to go", poll=0.2)
        for v in docker("volume", "ls", "-q", "--filter",
                        f"label=com.docker.stack.namespace={self.name}").split():
            docker("volume", "rm", v)
