#!/usr/bin/env python3
"""The front door: set up whatever is missing, then run the main job or the test suite.

    python3 make.py run [ARGS...]    # system/run.py on the default scenario; ARGS go to run.py
    python3 make.py test [ARGS...]   # the whole test suite (pytest -q); ARGS go to pytest
    python3 make.py test --fast [ARGS...]   # the fast tiers only: pytest -m "not slow and not interop"
    python3 make.py setup            # only set up the environment
    python3 make.py lock             # rewrite constraints.txt from the environment (pip freeze)

Works from any folder and with no virtual environment active. The environment is `.venv` in the
repository: the project installed editable with every extra of pyproject.toml, at the exact
versions of constraints.txt. A stamp inside `.venv` (a hash of pyproject.toml, constraints.txt,
the Python version and the install command) says it is up to date, so a second call installs
nothing. `run` keeps the current folder (relative paths in ARGS mean what they say); `test` runs
in the repository, as pytest's configuration expects.

Exit codes: those of run.py / pytest; 2 when this Python cannot make the environment (too old,
no venv module) or the environment is not ours; 1 when pip fails.

Safe to run twice at once: the set-up holds ``.venv.lock`` beside .venv (flock) while it looks at
and changes .venv; a second call waits for it and then finds the environment ready. The .venv's
Python is asked at most PROBE_TIMEOUT seconds to answer (a hanging one is made anew), and the
stamp lists every distribution the set-up installed, with its version: one missing or changed
since (e.g. a `pip uninstall numpy` in .venv) makes the next call install again.

This file is written in syntax old Pythons can parse (no f-strings, no annotations), so that a
too old Python gets a message instead of a SyntaxError.
"""
from __future__ import print_function

import hashlib
import os
import re
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.abspath(__file__))
VENV = os.path.join(ROOT, ".venv")
PYPROJECT = os.path.join(ROOT, "pyproject.toml")
CONSTRAINTS = os.path.join(ROOT, "constraints.txt")
STAMP_NAME = "quadrotor-cosim.stamp"
PROJECT_NAME = "quadrotor-cosim"
MIN_PYTHON = (3, 10)          # pyproject.toml's requires-python
MIN_PIP = "23.1"              # editable installs of a pyproject-only project (PEP 660) and -c
INSTALL_SCHEME = "3"          # our rule: bump when the install command or the stamp changes meaning
PROBE_TIMEOUT = 30            # seconds the .venv's Python may take to answer (our rule; a hang is broken)
LOCK_NAME = ".venv.lock"      # beside .venv: one set-up at a time
VERBS = ("run", "test", "setup", "lock")
# `test --fast`: the tiers a developer runs between edits (docs/contributing.md, "Tests"); CI and
# `test` without it run everything.
FAST_SELECTION = "not slow and not interop"

# Native builds and the Debian package that provides each tool (other tools are optional).
NATIVE_TOOLS = (
    ("cc", "gcc", "the C plant FMU (QuadrotorC) and the native FMU binaries for Linux"),
    ("x86_64-w64-mingw32-gcc", "gcc-mingw-w64-x86-64", "the win64 binaries of the native FMUs"),
)


def say(msg):
    print("make.py: " + msg, file=sys.stderr)
    sys.stderr.flush()


class FrontDoorError(Exception):
    """A problem the user can fix; carries the exit code."""

    def __init__(self, message, code):
        Exception.__init__(self, message)
        self.code = code


# ---------------------------------------------------------------- decisions (no side effects)

def python_problem(version_info):
    """A message when this Python is too old for the project, else None."""
    if tuple(version_info[:2]) < MIN_PYTHON:
        return ("Python %d.%d is too old: quadrotor-cosim needs Python >= %d.%d "
                "(pyproject.toml requires-python). Run this script with a newer one, "
                "e.g. python3.11 make.py ..." % (tuple(version_info[:2]) + MIN_PYTHON))
    return None


def venv_module_problem():
    """A message when this Python cannot create virtual environments, else None."""
    missing = []
    for name in ("venv", "ensurepip"):
        try:
            __import__(name)
        except ImportError:
            missing.append(name)
    if not missing:
        return None
    minor = "%d.%d" % sys.version_info[:2]
    return ("this Python (%s) cannot create a virtual environment: module %s is missing. "
            "On Debian/Ubuntu install the package python3-venv (or python%s-venv): "
            "apt-get install python3-venv" % (sys.executable, " and ".join(missing), minor))


def extras_of(pyproject_text):
    """The names of [project.optional-dependencies] (a small reader: no tomllib before 3.11)."""
    names = []
    inside = False
    for line in pyproject_text.splitlines():
        stripped = line.strip()
        if stripped.startswith("["):
            inside = stripped == "[project.optional-dependencies]"
            continue
        if inside:
            m = re.match(r'^"?([A-Za-z0-9][A-Za-z0-9._-]*)"?\s*=\s*\[', stripped)
            if m:
                names.append(m.group(1))
    return names


def install_command(python, extras):
    """The pip command that installs the project into the environment."""
    target = "." + ("[" + ",".join(extras) + "]" if extras else "")
    return [python, "-m", "pip", "install", "-c", CONSTRAINTS, "-e", target]


def python_version_tag(version_info=None):
    v = sys.version_info if version_info is None else version_info
    return "%d.%d" % (v[0], v[1])


def stamp_for(pyproject_bytes, constraints_bytes, version_tag, extras):
    """What the stamp in .venv must say for the environment to be up to date."""
    h = hashlib.sha256()
    for part in (INSTALL_SCHEME.encode(), version_tag.encode(), ",".join(extras).encode(),
                 pyproject_bytes, constraints_bytes):
        h.update(hashlib.sha256(part).digest())
    return h.hexdigest()


def venv_python(venv):
    if os.name == "nt":
        return os.path.join(venv, "Scripts", "python.exe")
    return os.path.join(venv, "bin", "python")


def venv_bin(venv):
    return os.path.join(venv, "Scripts" if os.name == "nt" else "bin")


def read_pyvenv_version(venv):
    """major.minor of the Python a venv was made with (pyvenv.cfg), or None."""
    try:
        with open(os.path.join(venv, "pyvenv.cfg")) as f:
            text = f.read()
    except (IOError, OSError):
        return None
    m = re.search(r"^\s*version(?:_info)?\s*=\s*(\d+)\.(\d+)", text, re.M)
    return "%s.%s" % (m.group(1), m.group(2)) if m else None


def python_runs(python, timeout=None):
    """The Python starts and answers within ``timeout`` seconds (default PROBE_TIMEOUT)."""
    return installed_distributions(python, timeout) is not None


_PROBE = ("import json, importlib.metadata as m, re\n"
          "d = {}\n"
          "for x in m.distributions():\n"
          "    n = x.metadata['Name']\n"
          "    if n: d[re.sub(r'[-_.]+', '-', n).lower()] = x.version\n"
          "print(json.dumps(d))\n")


def installed_distributions(python, timeout=None):
    """{normalised name: version} of every distribution the Python sees, or None when it does not
    start, fails or does not answer within ``timeout`` seconds (it is killed then)."""
    import json
    timeout = PROBE_TIMEOUT if timeout is None else timeout
    try:
        proc = subprocess.Popen([python, "-c", _PROBE], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                stdin=subprocess.DEVNULL)
    except OSError:
        return None
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return None
    if proc.returncode != 0:
        return None
    try:
        found = json.loads(out.decode("utf-8", "replace"))
    except ValueError:
        return None
    return found if isinstance(found, dict) else None


TOOLS = ("pip", "setuptools", "wheel")   # the venv's own tools: upgrading them breaks no claim


def stamp_text(expected_stamp, distributions):
    """The stamp: the hash of what was installed from, then every distribution it installed."""
    lines = [expected_stamp] + ["%s==%s" % (n, v) for n, v in sorted(distributions.items()) if n not in TOOLS]
    return "\n".join(lines) + "\n"


def missing_claims(claims, installed):
    """What breaks the first of a stamp's claims ('name==version') in ``installed``, or None."""
    for line in claims:
        name, _, version = line.partition("==")
        have = installed.get(name)
        if have is None:
            return "%s %s is missing from .venv" % (name, version)
        if have != version:
            return "%s is %s in .venv, the set-up installed %s" % (name, have, version)
    return None


def venv_state(venv, expected_stamp, version_tag, runs=python_runs, installed=installed_distributions):
    """(action, reason): action is 'ok', 'create', 'recreate', 'update' or 'foreign'."""
    if not os.path.lexists(venv):
        return "create", "no .venv yet"
    if not os.path.isdir(venv):
        return "foreign", ".venv exists and is not a folder"
    if not os.path.isfile(os.path.join(venv, "pyvenv.cfg")):
        if not os.listdir(venv):
            return "create", ".venv is empty"
        return "foreign", ".venv has files but no pyvenv.cfg: not a virtual environment"
    python = venv_python(venv)
    if not os.path.isfile(python):
        return "recreate", ".venv is broken: it has no Python"
    made_with = read_pyvenv_version(venv)
    if made_with != version_tag:
        return "recreate", ".venv was made with Python %s, this is Python %s" % (made_with, version_tag)
    if not runs(python):
        return "recreate", (".venv is broken: its Python does not start or does not answer within %d s"
                            % PROBE_TIMEOUT)
    try:
        with open(os.path.join(venv, STAMP_NAME)) as f:
            lines = f.read().split()
    except (IOError, OSError):
        return "recreate", ".venv is partial: its set-up never completed"
    if not lines or lines[0] != expected_stamp:
        return "update", "pyproject.toml, constraints.txt or the install command changed"
    if len(lines) > 1:       # what the stamp claims is checked, not trusted
        have = installed(python)
        if have is None:
            return "recreate", ".venv is broken: its Python does not answer within %d s" % PROBE_TIMEOUT
        broken = missing_claims(lines[1:], have)
        if broken:
            return "update", broken
    return "ok", "environment up to date"


NOTES_NAME = "quadrotor-cosim.notes"   # in .venv: the notes already said (one-time notes)


def unseen_notes(notes, seen_path):
    """The notes not said before in this environment (recorded in ``seen_path``); a note whose
    cause is gone is forgotten, so it is said again if the cause comes back."""
    try:
        with open(seen_path) as fh:
            seen = set(fh.read().splitlines())
    except OSError:
        seen = set()
    fresh = [n for n in notes if n not in seen]
    if set(notes) != seen:
        try:
            with open(seen_path, "w") as fh:
                fh.write("".join(n + "\n" for n in notes))
        except OSError:
            return notes
    return fresh


def native_notes(which=shutil.which, environ=os.environ):
    """One line for each native build tool that is absent, naming the Debian package."""
    if os.name == "nt":
        return []
    notes = []
    for tool, package, what in NATIVE_TOOLS:
        exe = tool
        if tool == "cc" and environ.get("CC"):
            exe = environ["CC"].split()[0]
        if which(exe) is None and not (tool == "cc" and which("gcc")):
            notes.append("no %s found: %s will not be built (Debian package %s: "
                         "apt-get install %s); everything else goes on" % (exe, what, package, package))
    return notes


def pytest_arguments(rest):
    """pytest's arguments for `make.py test REST`: -q, and --fast as the fast tiers' selection."""
    args = ["-q"]
    if "--fast" in rest:
        args += ["-m", FAST_SELECTION]
        rest = [a for a in rest if a != "--fast"]
    return args + list(rest)


def constraints_lines(freeze_output, version_tag):
    """constraints.txt entries from `pip freeze` output: the project itself and comments left out."""
    out = []
    for line in freeze_output.splitlines():
        line = line.strip()
        if not line or line.startswith("#") or line.startswith("-e "):
            continue
        name = re.split(r"[=<>!~ @;\[]", line, 1)[0]
        if re.sub(r"[-_.]+", "-", name).lower() == PROJECT_NAME:
            continue
        out.append('%s ; python_version == "%s"' % (line, version_tag))
    return sorted(out, key=str.lower)


# ---------------------------------------------------------------- actions

def _read(path, what):
    try:
        with open(path, "rb") as f:
            return f.read()
    except (IOError, OSError) as e:
        raise FrontDoorError("cannot read %s (%s): %s" % (os.path.relpath(path, ROOT), what, e), 2)


def _base_python():
    """The interpreter to make .venv with: never one inside a virtual environment."""
    if sys.prefix == getattr(sys, "base_prefix", sys.prefix):
        return sys.executable
    minor = "%d.%d" % sys.version_info[:2]
    candidates = [getattr(sys, "_base_executable", None)]
    bindir = os.path.join(sys.base_prefix, "Scripts" if os.name == "nt" else "bin")
    candidates += [os.path.join(bindir, n) for n in ("python" + minor, "python3", "python",
                                                     "python.exe")]
    for c in candidates:
        if c and os.path.isfile(c) and not os.path.abspath(c).startswith(os.path.abspath(sys.prefix) + os.sep):
            return c
    return sys.executable


def _run(cmd, what, cwd=ROOT):
    say("$ " + " ".join(cmd))
    try:
        code = subprocess.call(cmd, cwd=cwd)
    except OSError as e:
        raise FrontDoorError("%s failed: cannot start %s: %s" % (what, cmd[0], e), 1)
    if code != 0:
        raise FrontDoorError("%s failed (exit %d); the output above says why (no network to the "
                             "package registry? a version in constraints.txt missing for this "
                             "platform?). Run the same command again when fixed." % (what, code), 1)


def _create_venv():
    problem = venv_module_problem()
    if problem:
        raise FrontDoorError(problem, 2)
    say("creating .venv with %s" % _base_python())
    cmd = [_base_python(), "-m", "venv", VENV]
    say("$ " + " ".join(cmd))
    code = subprocess.call(cmd)
    if code != 0:
        if os.path.isdir(VENV):
            shutil.rmtree(VENV, ignore_errors=True)
        raise FrontDoorError("creating the virtual environment failed (exit %d). On Debian/Ubuntu "
                             "this usually means the package python3-venv is missing: "
                             "apt-get install python3-venv" % code, 2)


def _pip_version(python):
    try:
        out = subprocess.check_output([python, "-m", "pip", "--version"], stderr=subprocess.STDOUT)
    except (OSError, subprocess.CalledProcessError):
        return None
    m = re.match(r"pip (\d+(?:\.\d+)*)", out.decode("utf-8", "replace"))
    return tuple(int(x) for x in m.group(1).split(".")) if m else None


def ensure_environment():
    """Make .venv current; return its Python."""
    problem = python_problem(sys.version_info)
    if problem:
        raise FrontDoorError(problem, 2)
    pyproject = _read(PYPROJECT, "the project's metadata")
    constraints = _read(CONSTRAINTS, "the exact versions to install")
    extras = extras_of(pyproject.decode("utf-8", "replace"))
    tag = python_version_tag()
    expected = stamp_for(pyproject, constraints, tag, extras)
    action, reason = venv_state(VENV, expected, tag)
    python = venv_python(VENV)
    if action == "ok":
        say(reason)
        return python
    if action == "foreign":
        raise FrontDoorError("%s (%s); move it away and run again" % (reason, VENV), 2)
    say(reason)
    if action == "recreate":
        say("removing .venv to make it anew")
        shutil.rmtree(VENV)
    if action in ("create", "recreate"):
        _create_venv()
    stamp_path = os.path.join(VENV, STAMP_NAME)
    if os.path.exists(stamp_path):
        os.remove(stamp_path)          # an interrupted update must not look complete
    have = _pip_version(python)
    if have is None or have < tuple(int(x) for x in MIN_PIP.split(".")):
        _run([python, "-m", "pip", "install", "pip>=" + MIN_PIP], "upgrading pip in .venv")
    say("installing the project and its dependencies (extras: %s) at the versions of "
        "constraints.txt (the first time takes a minute or more)" % (", ".join(extras) or "none"))
    _run(install_command(python, extras), "installing the dependencies")
    have = installed_distributions(python)
    if have is None:
        raise FrontDoorError(".venv's Python does not answer after the install (within %d s)" % PROBE_TIMEOUT, 1)
    with open(stamp_path + ".part", "w") as f:
        f.write(stamp_text(expected, have))
    os.replace(stamp_path + ".part", stamp_path)
    say("environment ready: .venv")
    return python


class SetupLock(object):
    """An exclusive flock on .venv.lock beside .venv while the environment is looked at and
    changed (a second set-up waits, saying for whom); nothing on systems without fcntl."""

    def __init__(self, path):
        self.path = path
        self.fd = None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except (IOError, OSError):
            holder = os.pread(self.fd, 200, 0).decode("utf-8", "replace").strip() or "another process"
            say("waiting for another set-up of .venv to finish (%s)" % holder)
            fcntl.flock(self.fd, fcntl.LOCK_EX)
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, ("pid %d" % os.getpid()).encode(), 0)
        return self

    def __exit__(self, *exc):
        self.release()

    def release(self):
        if self.fd is not None:
            try:
                os.ftruncate(self.fd, 0)
            except OSError:
                pass
            os.close(self.fd)      # the flock goes with it
            self.fd = None


def child_environment():
    """The environment of an activated .venv, whatever is active in the caller's."""
    env = dict(os.environ)
    env.pop("PYTHONHOME", None)
    env["VIRTUAL_ENV"] = VENV
    env["PATH"] = venv_bin(VENV) + os.pathsep + env.get("PATH", "")
    return env


def _hand_over(cmd, cwd):
    """Run cmd as this process (exec on POSIX: signals and exit code go straight to it)."""
    sys.stdout.flush()
    sys.stderr.flush()
    env = child_environment()
    if os.name == "nt":
        try:
            return subprocess.call(cmd, cwd=cwd, env=env)
        except KeyboardInterrupt:
            return 130
    os.chdir(cwd)
    os.execve(cmd[0], cmd, env)
    return 1  # not reached


def lock(python):
    """Rewrite constraints.txt from the environment's installed set."""
    out = subprocess.check_output([python, "-m", "pip", "freeze", "--exclude-editable"])
    tag = subprocess.check_output([python, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"])
    tag = tag.decode().strip()
    lines = constraints_lines(out.decode("utf-8", "replace"), tag)
    header = [
        "# The exact versions CI installs (python3 make.py installs from this file: pip -c).",
        "# Generated by `python3 make.py lock` from a tested .venv: pip freeze, minus the project.",
        "# Each pin applies on Python %s only, the version it was tested on; other Pythons" % tag,
        "# resolve within the ranges of pyproject.toml. How to refresh: README.md, Quick start.",
    ]
    with open(CONSTRAINTS, "w") as f:
        f.write("\n".join(header + lines) + "\n")
    say("wrote constraints.txt: %d pins for Python %s" % (len(lines), tag))


def main(argv):
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(__doc__.strip())
        return 0 if argv else 2
    verb, rest = argv[0], argv[1:]
    if verb not in VERBS:
        say("unknown command %r: expected one of %s (python3 make.py --help)" % (verb, ", ".join(VERBS)))
        return 2
    if verb == "lock":
        python = venv_python(VENV)
        if not os.path.isfile(python):
            raise FrontDoorError("no .venv to lock from: run python3 make.py setup first", 2)
        lock(python)
        return 0
    with SetupLock(os.path.join(ROOT, LOCK_NAME)):
        python = ensure_environment()
    for note in unseen_notes(native_notes(), os.path.join(VENV, NOTES_NAME)):
        say("note: " + note + " (said once per environment)")
    if verb == "setup":
        return 0
    if verb == "run":
        return _hand_over([python, os.path.join(ROOT, "system", "run.py")] + rest, os.getcwd())
    args = pytest_arguments(rest)
    if "--fast" in rest:
        say("the fast tiers: pytest -m %r (everything: python3 make.py test)" % FAST_SELECTION)
    return _hand_over([python, "-m", "pytest"] + args, ROOT)


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except FrontDoorError as e:
        say("error: %s" % e)
        sys.exit(e.code)
    except KeyboardInterrupt:
        say("interrupted")
        sys.exit(130)
    except Exception as e:  # no traceback for the user: say what failed
        say("error: %s: %s" % (type(e).__name__, e))
        sys.exit(1)
