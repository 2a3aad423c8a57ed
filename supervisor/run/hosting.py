"""One network run on its Zenoh session: an embedded router on a free loopback port by default
(so two runs can go side by side), or a client of a router (``-e``); the security settings, the
live Foxglove view, the run itself (supervisor/run/network_run.py), however it ends."""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from protocol.errors import EtcnetError
from protocol.scenario import Scenario
from protocol.wire import keys
from supervisor.credentials import Secrets, load_secrets, make_secrets
from supervisor.run.endings import Signals
from supervisor.run.network_run import RunOptions, Supervisor
from supervisor.runfolder.files import fresh_folder
from supervisor.view.foxglove_live import start_live
from transport.config import free_port, make_config
from transport.flags import ZenohFlags
from transport.liveliness import live_tokens
from transport.session import open_session, quiet_logs
from transport.settings import SUPERVISOR_USER, tls
from transport.supervisor_link import SupervisorLink

if TYPE_CHECKING:
    import zenoh


@dataclass(frozen=True)
class Hosting:
    """Where the run's session is and how it is secured (what ``etcnet run`` was told)."""

    zenoh: ZenohFlags
    secure: str | None = None  # --secure DIR; "" is the run folder's secrets/
    router_timeout: float = 30.0  # with -e: give up on a router that never answers
    foxglove: int | None = None
    overwrite: bool = False


def endpoints(flags: ZenohFlags) -> tuple[str, str, list[str]]:
    """``(mode, the endpoint agents connect to, what the session listens on)``."""
    if flags.connect:
        return flags.mode or "client", flags.connect[0], list(flags.listen)
    listen = list(flags.listen) or [f"tcp/127.0.0.1:{free_port()}"]
    return flags.mode or "router", listen[0].replace("0.0.0.0", "127.0.0.1"), listen


def security(h: Hosting, out: Path, N: int) -> tuple[list[tuple[str, str]], Secrets | None]:
    """Session settings for ``--secure`` and TLS, and the credentials if any: an embedded
    router makes them, a client of a router reads the supervisor's."""
    f = h.zenoh
    extra = tls(f.tls_ca, f.tls_cert, f.tls_key)
    if h.secure is None:
        return extra, None
    folder = (Path(h.secure) if h.secure else out / "secrets").resolve()
    if not f.connect:
        found = make_secrets(folder, N)
        return extra + found.router_settings(), found
    found = load_secrets(folder)
    return extra + found.client_settings(SUPERVISOR_USER), found


def host(sc: Scenario, opts: RunOptions, h: Hosting, say: Callable[[str], None]
         ) -> tuple[dict, str | None]:
    """Run ``sc`` with ``opts`` on the session ``h`` says (``opts.endpoint``, ``client`` and
    ``secrets`` are filled in here); the summary and, if an unexpected error ended the run, its
    traceback."""
    f = h.zenoh
    mode, endpoint, listen = endpoints(f)
    created = not opts.out.exists()
    fresh_folder(opts.out, h.overwrite)  # empty from here on: a refusal below leaves it so
    started = [False]
    try:
        return _hosted(sc, opts, h, say, mode, endpoint, listen, started)
    except (EtcnetError, ValueError, OSError):
        if not started[0]:
            # bad input (an endpoint, a --cfg, a TLS file, a busy --foxglove port): exit 2 and
            # no run folder, as for every other refusal
            _undo(opts.out, created)
        raise


def _undo(out: Path, created: bool) -> None:
    """The folder as it was before the refused run: gone if we made it, else empty again."""
    shutil.rmtree(out, ignore_errors=True)
    if not created:
        out.mkdir()


def _hosted(sc: Scenario, opts: RunOptions, h: Hosting, say: Callable[[str], None], mode: str,
            endpoint: str, listen: list[str], started: list[bool]) -> tuple[dict, str | None]:
    f = h.zenoh
    extra, creds = security(h, opts.out, sc.N)
    if f.connect:
        # a supervisor gives up on a router that never answers (agents started by hand wait)
        extra = extra + [("connect/timeout_ms", str(int(h.router_timeout * 1000)))]
    conf = make_config(mode, f.connect, listen, f.config, f.cfg, extra)
    opts = replace(opts, endpoint=endpoint, client=mode == "client", secrets=creds)
    quiet_logs()
    with open_session(conf, f.connect, say) as session:
        if f.connect:
            _no_other_supervisor(session, opts.run_id)
        sup = Supervisor(lambda put, scenario: SupervisorLink(session, opts.run_id, put, opts.client,
                                                              scenario), sc, opts, _fault_hook())
        sup.rec.log(f"run {opts.run_id}: {sc.name}, rule {sc.trigger.spec}, N = {sc.N}, scale "
                    f"{opts.scale:g}, {mode} session on {endpoint}; folder {opts.out}")
        cred_flag = "" if opts.secrets is None else f" --credentials {opts.secrets.cred(SUPERVISOR_USER)}"
        sup.rec.log(f"watch it from any terminal: etcnet watch {opts.run_id} -e {endpoint}{cred_flag}")
        live = None
        try:
            live = start_live(h.foxglove, sup.view, sup.rec)
            with Signals() as signals:
                started[0] = True  # from here on every ending writes its run folder
                summary = sup.execute(signals)
        finally:
            if live is not None:
                live.close()
            sup.close()
    return summary, sup.trace


def _fault_hook() -> "Callable[[], None] | None":
    """Test hook: ``ETCNET_TEST_FAULT=monitor`` raises an unexpected exception once the run has
    started (``tests/system/test_endings.py``: how an unexpected error ends a run)."""
    if os.environ.get("ETCNET_TEST_FAULT") != "monitor":
        return None

    def fault() -> None:
        raise RuntimeError("injected fault (ETCNET_TEST_FAULT=monitor)")
    return fault


def _no_other_supervisor(session: "zenoh.Session", run_id: str) -> None:
    """Two supervisors on one run id would both send the start: refuse the second."""
    if live_tokens(session, keys.supervisor_alive(run_id)):
        raise ValueError(f"--run-id {run_id}: a supervisor of this run is already live on that router")
