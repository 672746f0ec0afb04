"""Dask clusters for the ensemble driver (ensemble.py): an existing scheduler's address checked
and reached, or a LocalCluster started whose workers ignore SIGINT, and stopped at once.

A scheduler address is checked before anything runs: malformed at once (``check_address``),
unreachable within ``CONNECT_TIMEOUT`` seconds (``open_client``): EnsembleError, nothing written.
A terminal's Ctrl-C reaches its whole process group: the LocalCluster's workers start with SIGINT
ignored (inherited across their exec; a SIGINT meanwhile waits, blocked, for this process) and
ignore it again when restarted (``dask_setup``, their preload), so the client decides and no
worker prints a traceback. After a stop request ``kill_workers`` ends them at once (a running
task cannot be interrupted otherwise).
"""
from __future__ import annotations

import logging
import os
from typing import Optional

from .errors import ConfigurationError


class EnsembleError(ConfigurationError):
    """An ensemble that cannot start (a bad spec, an unreachable scheduler): nothing ran."""


# Dask monitoring that competes with a CPU-bound run for the worker's GIL: the statistical
# profiler samples every thread's stack every 10 ms and the event loop ticks every 20 ms. Off /
# slower for the LocalCluster; results are unaffected. For an existing cluster start the workers
# with the same settings, e.g.
# DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL=1s
LOCAL_WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                       "distributed.admin.tick.interval": "1s",
                       "distributed.admin.system-monitor.interval": "2s",
                       # dask_setup below: a worker (re)started at any time ignores SIGINT
                       "distributed.worker.preload": [__name__]}
CONNECT_TIMEOUT = 5.0    # s to reach an existing scheduler (our rule)


def dask_setup(worker=None) -> None:
    """A LocalCluster worker's preload (LOCAL_WORKER_CONFIG): it ignores SIGINT (see the module
    docstring); its first start inherits the ignoring from open_client."""
    import signal
    import threading
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


SCHEMES = ("tcp", "tls", "ucx", "inproc", "ws", "wss")


def check_address(scheduler) -> str:
    """A Dask scheduler address ``SCHEME://HOST:PORT`` (scheme tcp when left out), checked without
    connecting: EnsembleError naming what is wrong."""
    import ipaddress
    import re
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise EnsembleError(f"--scheduler {scheduler!r}: expected an address tcp://HOST:PORT")
    text = scheduler.strip()
    if "\0" in text or any(c.isspace() for c in text):
        raise EnsembleError(f"--scheduler {scheduler!r}: an address holds no spaces or control characters; "
                            f"expected tcp://HOST:PORT")
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme not in SCHEMES:
        raise EnsembleError(f"--scheduler {scheduler!r}: unknown scheme {scheme!r} (one of {', '.join(SCHEMES)})")
    if scheme == "inproc":
        return text
    m = re.fullmatch(r"(\[[^\]]*\]|[^:/\[\]]+):([0-9]{1,5})", rest)
    if not m:
        raise EnsembleError(f"--scheduler {scheduler!r}: expected {scheme}://HOST:PORT (a host name or address "
                            f"and a port number)")
    host, port = m.group(1), int(m.group(2))
    if not 1 <= port <= 65535:
        raise EnsembleError(f"--scheduler {scheduler!r}: port {port} is outside 1..65535")
    if host.startswith("["):
        try:
            ipaddress.IPv6Address(host[1:-1])
        except ValueError:
            raise EnsembleError(f"--scheduler {scheduler!r}: {host} is not an IPv6 address") from None
    elif not re.fullmatch(r"[A-Za-z0-9]([A-Za-z0-9.-]{0,252})", host) or ".." in host:
        raise EnsembleError(f"--scheduler {scheduler!r}: {host!r} is not a host name or address")
    return f"{scheme}://{rest}"


def open_client(scheduler: Optional[str] = None, workers: int = 2, connect_timeout: float = CONNECT_TIMEOUT):
    """(client, cluster): a Dask client of an existing scheduler (cluster None), or of a new
    LocalCluster of ``workers`` one-thread worker processes (close both when done).

    Raises EnsembleError when the address is malformed (at once) or the scheduler cannot be
    reached within ``connect_timeout`` seconds."""
    import signal
    import threading

    import dask
    from dask.distributed import Client, LocalCluster
    if scheduler is not None:
        address = check_address(scheduler)
        try:
            return Client(address, timeout=connect_timeout), None
        except (OSError, TimeoutError, ValueError, MemoryError, TypeError) as e:   # nothing ran (exit 2)
            raise EnsembleError(f"cannot reach the Dask scheduler at {scheduler!r} within "
                                f"{connect_timeout:g} s: {type(e).__name__}: {e}") from None
    main = threading.current_thread() is threading.main_thread()
    if main:   # the workers start ignoring SIGINT; a SIGINT meanwhile waits (blocked) for the handler
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with dask.config.set(LOCAL_WORKER_CONFIG):   # forwarded to the worker processes
            # silence_logs: the worker processes share this process's stderr, and their shutdown
            # races (a heartbeat to a closing scheduler) print tracebacks at the user; a run's own
            # failure is a result, not a log line
            # the scheduler's HTTP server listens whatever the dashboard setting (distributed's
            # node.start_http_server): a free port on loopback, so no "Port 8787 is already in use"
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL)
    finally:
        if main:
            signal.signal(signal.SIGINT, handler)
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    try:
        return Client(cluster), cluster
    except BaseException:
        cluster.close()
        raise


def kill_workers(cluster) -> list[str]:
    """SIGKILL every worker process of the LocalCluster; their working folders."""
    import signal
    dirs = []
    for nanny in list(getattr(cluster, "workers", {}).values()):
        proc = getattr(getattr(nanny, "process", None), "process", None)
        pid = getattr(proc, "pid", None)
        worker_dir = getattr(nanny, "worker_dir", None)
        if isinstance(worker_dir, str):
            dirs.append(worker_dir)
        if pid:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
    return dirs
