"""Start and stop ROS node executables as child processes (our stand-in for ``ros2 launch``).

There is no ``launch`` on PyPI, so tests, the optimizer and ``flap fly`` start nodes through
this module: each node is a separate process (real DDS between them), started with the
environment passed through unchanged (the ROS wheels' bootstrapper needs its own variables
intact), logging to a file, and stopped by PID: SIGINT first, then SIGTERM, then SIGKILL.
A node started with ``die_with_parent`` also gets SIGTERM from the kernel when the process
that started it dies, even by SIGKILL, so a killed optimizer leaves no sim instance behind.
Also ``stop_on_signals``, the one interruption idiom of the flap processes (a flag, never an
exception raised from a signal handler). ROS-free: it imports neither rclpy nor flap_msgs.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, MutableMapping, Sequence
from pathlib import Path
from typing import Any

LOG = logging.getLogger(__name__)

#: The Fast DDS profile that removes the random 2.5 s participant-discovery delay.
FAST_DISCOVERY_PROFILE = (
    Path(__file__).resolve().parents[1] / 'config' / 'fastdds_fast_discovery.xml')


def find_fast_discovery_profile() -> Path | None:
    """Locate the fast-discovery profile in the source tree or an installed share directory."""
    if FAST_DISCOVERY_PROFILE.is_file():
        return FAST_DISCOVERY_PROFILE
    prefix = Path(sys.prefix) / 'share' / 'flap_sim' / 'config' / 'fastdds_fast_discovery.xml'
    return prefix if prefix.is_file() else None


#: The domains the project picks from at random (ROS_DOMAIN_ID; 0 is ROS's default, left alone).
DOMAIN_RANGE = (1, 101)


def domains_in_use() -> set[int]:
    """ROS domains that running processes of this machine were started with: ``ROS_DOMAIN_ID``
    in ``/proc/<pid>/environ`` (those this user may read; a process's start environment, so one
    that set the variable itself shows it only in its children). Empty where there is no /proc."""
    used: set[int] = set()
    for environ in Path('/proc').glob('[0-9]*/environ'):
        try:
            data = environ.read_bytes()
        except OSError:  # gone, or another user's
            continue
        for entry in data.split(b'\0'):
            if entry.startswith(b'ROS_DOMAIN_ID='):
                with contextlib.suppress(ValueError):
                    used.add(int(entry[len(b'ROS_DOMAIN_ID='):]))
    return used


def pick_domains(n: int = 1, in_use: set[int] | None = None) -> list[int]:
    """``n`` consecutive ROS domains in ``DOMAIN_RANGE``, at random among the blocks that no
    running process uses (``domains_in_use``), so that a test run, a flight or an optimizer
    started beside another does not share its nodes; any block when none is free."""
    lo, hi = DOMAIN_RANGE
    if not 1 <= n <= hi - lo + 1:
        raise ValueError(f'n={n} outside the allowed range [1, {hi - lo + 1}]')
    busy = domains_in_use() if in_use is None else in_use
    bases = list(range(lo, hi - n + 2))
    free = [b for b in bases if not any(b + i in busy for i in range(n))]
    base = random.SystemRandom().choice(free or bases)
    return [base + i for i in range(n)]


def ros_environment(domain_id: int | None = None, log_dir: str | os.PathLike[str] | None = None,
                    base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Return an environment for ROS processes: loopback discovery, a domain, fast discovery.

    ``domain_id`` None keeps ``ROS_DOMAIN_ID`` from ``base`` or picks a free one
    (``pick_domains``).
    """
    env = dict(os.environ if base is None else base)
    if domain_id is None:
        domain_id = int(env.get('ROS_DOMAIN_ID') or pick_domains(1)[0])
    if not 0 <= domain_id <= 101:
        raise ValueError(f'ROS_DOMAIN_ID={domain_id} outside the allowed range [0, 101]')
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    profile = find_fast_discovery_profile()
    if profile is not None:
        env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(profile))
    if log_dir is not None:
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        env['ROS_LOG_DIR'] = str(log_dir)
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


#: The variables of ``ros_environment`` that decide how a participant discovers others.
DISCOVERY_KEYS = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTRTPS_DEFAULT_PROFILES_FILE')


def prepare_own_environment(environ: MutableMapping[str, str] | None = None) -> None:
    """Before ``rclpy.init`` in a process that starts nodes: its own participant discovers like
    them (loopback only, the fast-discovery profile; ``ros_environment``), unless the user set
    these variables. ``environ`` defaults to ``os.environ``."""
    environ = os.environ if environ is None else environ
    defaults = ros_environment(0, base={})
    for key in DISCOVERY_KEYS:
        if key in defaults:
            environ.setdefault(key, defaults[key])


def executable(name: str) -> str:
    """Path of a node executable: beside the running interpreter (venv), else on PATH."""
    local = Path(sys.executable).parent / name
    if local.exists():
        return str(local)
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f'node executable {name!r} not found (run scripts/setup.sh)')
    return found


@contextlib.contextmanager
def stop_on_signals(stop: threading.Event, wake: Callable[[], None] | None = None
                    ) -> Iterator[threading.Event]:
    """While inside, SIGINT and SIGTERM set ``stop`` and call ``wake`` instead of raising.

    The one interruption idiom of the flap processes: a spin loop checks the flag between
    callbacks (``wake`` triggers a guard condition so that it does at once), and code that waits
    outside a spin checks it in its wait loop. Nothing raises at an arbitrary point of the main
    thread, so every ``finally`` runs in order; a second signal only sets the flag again. The
    previous handlers are restored on leaving. Only the main thread can install handlers:
    elsewhere nothing is installed and ``stop`` is only what the caller sets.
    """
    def on_signal(signum: int, frame: object) -> None:
        stop.set()
        if wake is not None:
            wake()

    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


#: prctl(2) option: the signal a process gets when its parent dies.
_PR_SET_PDEATHSIG = 1


def _parent_death_signal_hook() -> Callable[[], None] | None:
    """A ``preexec_fn`` that asks the kernel for SIGTERM when the parent dies (Linux), or None.

    libc's ``prctl`` is resolved here, in the parent, so that the child between fork and exec
    runs only the call itself (``preexec_fn`` must not take locks other threads may hold)."""
    if not sys.platform.startswith('linux'):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    parent = os.getpid()

    def hook() -> None:
        prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM))
        if os.getppid() != parent:  # the parent died before the request took effect
            os.kill(os.getpid(), signal.SIGTERM)

    return hook


class NodeProcess:
    """One node executable running as a child process; a context manager that stops it.

    ``die_with_parent``: the kernel sends the node SIGTERM when this process dies (Linux), so a
    node is not orphaned by a SIGKILL of its starter. The node must be started from a thread
    that lives as long as the process (the main thread): the kernel watches the starting
    thread."""

    def __init__(self, name: str, args: Sequence[str] = (), *,
                 env: Mapping[str, str] | None = None,
                 log_path: str | os.PathLike[str] | None = None,
                 die_with_parent: bool = False) -> None:
        self.name = name
        self.args = [executable(name), *args]
        self.env = dict(os.environ if env is None else env)
        self.log_path = Path(log_path) if log_path else None
        self.die_with_parent = die_with_parent
        self.process: subprocess.Popen[bytes] | None = None

    @property
    def pid(self) -> int | None:
        """PID of the running process, or None."""
        return self.process.pid if self.process else None

    def start(self) -> NodeProcess:
        """Start the process (stdout and stderr go to the log file, or are discarded)."""
        if self.log_path is not None:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            out = open(self.log_path, 'ab')
        else:
            out = open(os.devnull, 'wb')
        hook = _parent_death_signal_hook() if self.die_with_parent else None
        with out:
            self.process = subprocess.Popen(
                self.args, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL, start_new_session=True, preexec_fn=hook)
        LOG.debug('started %s pid %d: %s', self.name, self.process.pid, ' '.join(self.args))
        return self

    def running(self) -> bool:
        """True while the process is alive."""
        return self.process is not None and self.process.poll() is None

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """Stop by SIGINT, then SIGTERM, then SIGKILL (``timeout_s`` to exit after each);
        return the exit code (None: never started)."""
        return stop_together([self], timeout_s)[0]

    def kill(self) -> None:
        """SIGKILL at once (tests of crash recovery)."""
        if self.running():
            assert self.process is not None
            self.process.kill()
            self.process.wait()

    def log_text(self) -> str:
        """What the process has written so far (for error messages)."""
        if self.log_path is None or not self.log_path.exists():
            return ''
        return self.log_path.read_text(errors='replace')

    def __enter__(self) -> NodeProcess:
        return self.start() if self.process is None else self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def wait_until(predicate, timeout_s: float, interval_s: float = 0.02) -> bool:  # type: ignore[no-untyped-def]
    """Poll ``predicate()`` until it is true or ``timeout_s`` passes; return its last value."""
    deadline = time.monotonic() + timeout_s
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(interval_s)


def stop_together(nodes: Sequence[NodeProcess], timeout_s: float = 5.0) -> list[int | None]:
    """Stop ``nodes`` all at once: SIGINT, then SIGTERM, then SIGKILL, each signal to every one
    still running, with ``timeout_s`` for them together to exit after it, so that their
    shutdowns (a DDS participant's teardown is about a second) overlap instead of adding up.
    Returns the exit codes in order (None: never started)."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        live = [(n.name, n.process) for n in nodes
                if n.process is not None and n.process.poll() is None]
        if not live:
            break
        for _, process in live:
            with contextlib.suppress(ProcessLookupError):
                process.send_signal(sig)
        deadline = time.monotonic() + timeout_s
        for name, process in live:
            try:
                process.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                LOG.warning('%s (pid %d) ignored %s', name, process.pid, sig.name)
    return [None if n.process is None else n.process.wait() for n in nodes]
