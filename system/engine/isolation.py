"""An FMU in its own worker process, behind the interface the master uses (libcosim's proxy-fmu).

``[components.NAME] isolation = "process"`` (or ``run.py --isolate`` for every component) gives
the master an ``IsolatedSlave`` instead of fmpy's ``FMU2Slave``: the same lifecycle methods and
the same three C-signature functions (``fmi2SetReal``, ``fmi2GetReal``, ``fmi2DoStep``) for the
hot loop, answered by a worker process that loads the FMU with fmpy. libcosim's proxy-fmu
(open-simulation-platform/proxy-fmu) does the same over Thrift for its co-simulation; here the
channel is a socket pair carrying pickled tuples.

One round trip per component and phase of a step: ``fmi2SetReal`` is buffered and sent with the
next ``fmi2GetReal`` or ``fmi2DoStep``; the outputs read after a ``fmi2DoStep`` (learnt at the
first step) come back with its reply.

Watchdog: every call waits at most ``timeout`` seconds (``[components.NAME] timeout``); then the
worker is killed. A stop request (SIGINT, SIGTERM, SIGHUP) while a call is under way kills the
worker ``STOP_GRACE`` seconds after it if the call has not returned, whatever the timeout. A crash (SIGSEGV, abort), an ``exit()`` or a hang in the FMU ends the run as a
``SimulationError`` naming the component, the simulation time and the cause; the rows up to the
last completed step are kept by the caller. The worker ignores terminal signals (its own session;
the master decides), dies with its parent (``PR_SET_PDEATHSIG``), and extracts the FMU into a
folder of the parent's, removed when the worker is closed.
"""
from __future__ import annotations

import ctypes
import os
import pickle
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from multiprocessing.connection import Connection
from pathlib import Path

from .archives import ROOT_PREFIX
from .compat import LOG_LABELS
from .errors import SimulationError



STOP_GRACE = 0.5   # s a call may go on after a stop request (below the C guard's second: cloop.GRACE_S)
POLL = 0.1         # s between looks at the stop request while a call is under way


def _stderr_open() -> bool:
    try:
        os.fstat(2)
        return True
    except OSError:
        return False


def _signal_name(code: int) -> str:
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f"signal {-code}"


class IsolatedSlave:
    """The part of fmpy's FMU2Slave the master uses, served by a worker process."""

    isolated = True

    def __init__(self, fmu: Path, guid: str, model_identifier: str, name: str, log: list,
                 timeout: float):
        self.name = self.instanceName = name
        self.timeout = float(timeout)
        self.log = log
        self.component = None
        self.t = 0.0
        self._pending: list = []
        self._after_step = None     # vr tuple of the outputs read after fmi2DoStep
        self._prefetched = None     # their values from the last fmi2DoStep reply
        self._keys: dict[int, tuple] = {}
        self.folder = Path(tempfile.mkdtemp(prefix=f"{ROOT_PREFIX}{os.getpid()}_iso_"))
        parent_sock, child_sock = socket.socketpair()
        code = f"import sys; from {__name__} import worker_main; worker_main(int(sys.argv[1]))"
        # the channel above 2: with this process's stdin/stdout closed the socket could be fd 0 or 1,
        # which the worker's DEVNULL stdin/stdout would replace (its traceback then reached the user)
        import fcntl
        child_fd = fcntl.fcntl(child_sock.fileno(), fcntl.F_DUPFD_CLOEXEC, 3)
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", code, str(child_fd)],
                pass_fds=[child_fd], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=None if _stderr_open() else subprocess.DEVNULL,
                start_new_session=True, close_fds=True)
        except OSError as e:
            shutil.rmtree(self.folder, ignore_errors=True)
            raise SimulationError(f"component {name}: cannot start its worker process: {e}", name, 0.0)
        finally:
            os.close(child_fd)
            child_sock.close()
        self.conn = Connection(os.dup(parent_sock.fileno()))
        parent_sock.close()
        try:
            self._call(("load", str(fmu), str(self.folder), guid, model_identifier, name), "loading the FMU")
        except BaseException:   # no worker or folder may outlive a failed load
            self.close()
            raise

    # ------------------------------------------------------------------ the channel
    def _dead(self, what: str, t: float, cause: str):
        self.kill()
        labels = LOG_LABELS
        raise SimulationError(f"component {self.name}: {what} failed at t = {t!r} s: {cause}", self.name, t,
                              [f"[{labels[s] if 0 <= s < 6 else s}] {m}" for n, s, m in self.log if n == self.name])

    def _call(self, msg, what: str, t: float | None = None):
        t = self.t if t is None else t
        if self.proc.poll() is not None:
            self._dead(what, t, self._exit_cause())
        try:
            self.conn.send(msg)
            ready = self._wait()
        except (OSError, EOFError):
            ready = True
        if ready is None:
            self.kill()
            raise KeyboardInterrupt(f"stopped on request: component {self.name} did not answer {what} at t = "
                                    f"{t!r} s within {STOP_GRACE:g} s of the request; its worker process was killed")
        if not ready:
            self._dead(what, t, f"no answer within its timeout of {self.timeout:g} s (hung); "
                                f"its worker process was killed")
        try:
            status, result, logs = self.conn.recv()
        except (OSError, EOFError, pickle.UnpicklingError):   # the socket closes when the process is gone
            self._dead(what, t, self._exit_cause())
        if logs:
            self.log.extend(logs)
        if status == "exc":
            raise _WorkerError(result)
        return result

    def _wait(self):
        """True when the answer is there, False after the timeout, None when a stop request was
        not followed by the answer within STOP_GRACE seconds."""
        from time import monotonic

        from . import signals
        end = monotonic() + self.timeout
        stopped_at = None
        while True:
            now = monotonic()
            if signals.stop_requested():
                stopped_at = now if stopped_at is None else stopped_at
                if now - stopped_at >= STOP_GRACE:
                    return None
            left = end - now
            if left <= 0:
                return False
            if self.conn.poll(min(POLL, left)):
                return True

    def _exit_cause(self) -> str:
        try:
            code = self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            return "its worker process stopped answering"
        if code < 0:
            return f"the FMU crashed its worker process ({_signal_name(code)})"
        return f"the FMU ended its worker process (exit status {code})"

    def kill(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.kill()
            except OSError:
                pass
            self.proc.wait()

    def close(self) -> None:
        """End the worker (politely, then by force) and remove its extraction folder."""
        try:
            if self.proc.poll() is None:
                try:
                    self.conn.send(("quit",))
                    self.proc.wait(timeout=min(self.timeout, 5.0))
                except (OSError, subprocess.TimeoutExpired):
                    pass
            self.kill()
        finally:
            self.conn.close()
            shutil.rmtree(self.folder, ignore_errors=True)

    # ------------------------------------------------------------------ lifecycle (FMU2Slave's names)
    def _lifecycle(self, msg, what):
        try:
            return self._call(msg, what)
        except _WorkerError as e:
            raise Exception(f"{what}: {e}") from None   # as FMU2Slave raises on a bad status

    def instantiate(self, callbacks=None, loggingOn=True):
        self._lifecycle(("instantiate", bool(loggingOn)), "fmi2Instantiate")
        self.component = 1   # a token: the worker holds the instance

    def setupExperiment(self, startTime=0.0, stopTime=None, tolerance=None):
        self.t = float(startTime)
        self._lifecycle(("setup", startTime, stopTime), "fmi2SetupExperiment")

    def enterInitializationMode(self):
        self._lifecycle(("enter",), "fmi2EnterInitializationMode")

    def exitInitializationMode(self):
        self._flush_sets("fmi2ExitInitializationMode")
        self._lifecycle(("exit",), "fmi2ExitInitializationMode")

    def _set(self, kind, vrs, values):
        self._lifecycle(("set", kind, list(vrs), list(values)), f"fmi2Set{kind}")

    def setReal(self, vr, value):
        self._set("Real", vr, value)

    def setInteger(self, vr, value):
        self._set("Integer", vr, value)

    def setBoolean(self, vr, value):
        self._set("Boolean", vr, value)

    def setString(self, vr, value):
        self._set("String", vr, value)

    def terminate(self):
        if self.component is not None and self.proc.poll() is None:
            self._lifecycle(("terminate",), "fmi2Terminate")

    def fmi2FreeInstance(self, component):
        if self.component is not None and self.proc.poll() is None:
            try:
                self._call(("free",), "fmi2FreeInstance")
            except (SimulationError, _WorkerError, KeyboardInterrupt):   # its worker goes anyway
                pass
        self.component = None

    # ------------------------------------------------------------------ the hot loop's functions
    def _key(self, vrs) -> tuple:
        k = self._keys.get(id(vrs))
        if k is None:   # the master's ctypes arrays live as long as the run
            k = self._keys[id(vrs)] = tuple(vrs)
        return k

    def _flush_sets(self, what):
        if self._pending:
            pending, self._pending = self._pending, []
            st = self._call(("get", pending, ()), what)[0]
            if st > 1:
                raise Exception(f"{what}: buffered fmi2SetReal returned status {st}")

    def set_real(self, instance, vrs, n, values) -> int:
        self._pending.append((self._key(vrs), values[:n]))
        self._just_stepped = False
        return 0

    def get_real(self, instance, vrs, n, values) -> int:
        key = self._key(vrs)
        if self._just_stepped:   # nothing happened since fmi2DoStep: its prefetched outputs hold
            self._just_stepped = False
            pre = self._prefetched
            if pre is not None and key == self._after_step:
                self._prefetched = None
                if pre[1]:
                    values[:n] = pre[1]
                return pre[0]
            if self._after_step is None:
                self._after_step = key   # learnt: these come back with the next fmi2DoStep
        pending, self._pending = self._pending, []
        st, vals = self._call(("get", pending, key), "fmi2GetReal")
        if vals:
            values[:n] = vals
        return st

    _just_stepped = False

    def do_step(self, instance, t, h, flag) -> int:
        pending, self._pending = self._pending, []
        st, vals = self._call(("step", pending, t, h, self._after_step), "fmi2DoStep", t)
        self.t = t + h
        self._just_stepped = True
        self._prefetched = (st, vals) if self._after_step is not None else None
        return st

    def functions(self) -> dict:
        return {"set": self.set_real, "get": self.get_real, "step": self.do_step}


class _WorkerError(Exception):
    """A Python exception in the worker (fmpy raising on an FMU status), as text."""


# ----------------------------------------------------------------------------- the worker
def _die_with_parent() -> None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG: a killed master takes its workers along
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass


def worker_main(fd: int) -> None:
    """Serve one FMU over ``fd`` until "quit" or EOF (see IsolatedSlave)."""
    _die_with_parent()
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, signal.SIG_IGN)   # the master decides; it kills this process if needed
    if os.getppid() == 1:
        os._exit(0)
    conn = Connection(fd)
    from . import archives, compat
    from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference
    log: list = []
    log_id = compat.new_log_id()
    compat.LOG_SINKS[log_id] = log
    slave = fns = cbs = None
    arrays: dict = {}

    def arrs(key):
        a = arrays.get(key)
        if a is None:
            a = arrays[key] = ((fmi2ValueReference * len(key))(*key), (fmi2Real * len(key))())
        return a

    def push(pending):
        worst = 0
        for key, vals in pending:
            vr, buf = arrs(key)
            buf[:] = vals
            worst = max(worst, fns["set"](slave.component, vr, len(key), buf))
        return worst

    def pull(key):
        if not key:
            return 0, None
        vr, buf = arrs(key)
        st = fns["get"](slave.component, vr, len(key), buf)
        return st, buf[:]

    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            break
        op = msg[0]
        try:
            if op == "step":
                _, pending, t, h, after = msg
                st = push(pending)
                if st <= 1:
                    st = max(st, fns["step"](slave.component, t, h, 1))
                vals = None
                if st <= 1 and after:
                    st2, vals = pull(after)
                    st = max(st, st2)
                result = (st, vals)
            elif op == "get":
                _, pending, key = msg
                st = push(pending)
                vals = None
                if st <= 1:
                    st2, vals = pull(key)
                    st = max(st, st2)
                result = (st, vals)
            elif op == "load":
                _, fmu, folder, guid, mid, name = msg
                unzip = Path(folder) / "fmu"
                archives.safe_extract(Path(fmu), unzip)
                slave = FMU2Slave(guid=guid, unzipDirectory=str(unzip), modelIdentifier=mid,
                                  instanceName=name)
                result = None
            elif op == "instantiate":
                cbs = compat.callbacks(log_id)
                slave.instantiate(callbacks=cbs, loggingOn=msg[1])
                f = compat.c_functions(slave)
                fns = {k: compat.gil_holding(f[k], k) for k in ("set", "get", "step")}
                result = None
            elif op == "setup":
                slave.setupExperiment(startTime=msg[1], stopTime=msg[2])
                result = None
            elif op == "enter":
                slave.enterInitializationMode()
                result = None
            elif op == "exit":
                slave.exitInitializationMode()
                result = None
            elif op == "set":
                _, kind, vrs, values = msg
                getattr(slave, f"set{kind}")(vrs, values)
                result = None
            elif op == "terminate":
                slave.terminate()
                result = None
            elif op == "free":
                slave.fmi2FreeInstance(slave.component)
                slave.component = None
                result = None
            elif op == "quit":
                break
            else:
                raise ValueError(f"unknown request {op!r}")
            reply = ("ok", result, log[:])
        except Exception as e:
            reply = ("exc", f"{type(e).__name__}: {e}", log[:])
        log.clear()
        try:
            conn.send(reply)
        except (OSError, EOFError):
            break
    conn.close()
    sys.stdout.flush()
    os._exit(0)   # pythonfmu's exit-time finaliser can abort an interpreter (compat.exit_process)
