"""One ROS node as its own OS process: start, watch, stop by PID with deadlines.

:class:`NodeProcess` starts an installed node executable with ``--ros-args`` (node name,
namespace, parameter files, single parameters, remappings), in the environment of a
:class:`~ur5_smfc.launch.environment.DomainLease` (own domain id, loopback discovery),
with stdout and stderr in log files. :meth:`NodeProcess.stop` ends it by its PID: SIGINT
(the node's clean shutdown), then SIGTERM, then SIGKILL, each with a deadline; it
returns the exit code. Each child runs in its own session, so a Ctrl+C in the terminal
reaches the orchestrator only, which then stops the nodes in the order it chooses (the
recorder last). Use the context manager (or ``try``/``finally``) so a node is stopped on
every path out of the orchestrating code.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Literal, Protocol

import yaml

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.launch.environment import TRANSPORT_VARIABLE, DomainLease
from ur5_smfc.launch.errors import LaunchError, ProcessStartError

__all__ = [
    "PACKAGE",
    "STOP_SIGNALS",
    "GroupStop",
    "NodeProcess",
    "Stoppable",
    "child_processes",
    "format_parameter_value",
    "node_children",
    "pid_alive",
    "read_peak_rss_mb",
    "resolve_executable",
    "ros_arguments",
    "stop_all",
    "write_params_file",
]

PACKAGE = "ur5_smfc"
"""Package whose ``lib/<package>/`` holds the node executables of an install prefix."""

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_KILL_WAIT_S = 5.0  # after SIGKILL the kernel ends the process; this only bounds the wait

STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)
"""The stages of a stop: the node's clean shutdown, then SIGTERM, then SIGKILL."""


def resolve_executable(name: str, *, prefix: Path | None = None) -> Path:
    """Find the executable of node ``name``.

    Search order: ``name`` itself if it contains a ``/``; else ``<prefix>/lib/ur5_smfc/<name>``
    when ``prefix`` is given (a colcon/ament install); else the ``bin`` directory of the
    running interpreter (the venv) and then ``PATH``.

    Raises:
        ProcessStartError: not found or not executable (the places searched are listed).
    """
    if "/" in name:
        candidates = [Path(name)]
    elif prefix is not None:
        candidates = [Path(prefix) / "lib" / PACKAGE / name]
    else:
        candidates = [Path(sys.executable).parent / name]
        found = shutil.which(name)
        if found:
            candidates.append(Path(found))
    for path in candidates:
        if path.is_file() and os.access(path, os.X_OK):
            return path
    where = [str(p) for p in candidates] + ([] if "/" in name or prefix is not None else ["$PATH"])
    raise ProcessStartError(
        f"node executable {name!r} not found (looked in {', '.join(where)}); is the package installed?"
    )


def format_parameter_value(value: object) -> str:
    """Render ``value`` for ``-p name:=value`` (YAML, as rcl parses it).

    Raises:
        ConfigurationError: a type ROS parameters cannot hold.
    """
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigurationError("parameter", value, "a finite number")
    ok_scalar = (bool, int, float, str)
    if isinstance(value, (list, tuple)):
        if not all(isinstance(v, ok_scalar) for v in value):
            raise ConfigurationError("parameter", value, "a list of bool, int, float or str")
        value = list(value)
    elif not isinstance(value, ok_scalar):
        raise ConfigurationError("parameter", value, "bool, int, float, str or a list of them")
    text = yaml.safe_dump(value, default_flow_style=True, width=2**31).strip()
    return text.removesuffix("\n...").removesuffix("...").strip()


def ros_arguments(
    *,
    node_name: str | None = None,
    namespace: str | None = None,
    params_files: Sequence[str | Path] = (),
    parameters: Mapping[str, object] | None = None,
    remappings: Mapping[str, str] | None = None,
    log_level: str | None = None,
) -> list[str]:
    """The ``--ros-args ...`` argument list (empty if there is nothing to pass).

    Raises:
        ConfigurationError: invalid node name, namespace, parameter name or value.
    """
    out: list[str] = []
    if node_name is not None:
        if not _NAME.match(node_name):
            raise ConfigurationError("node_name", node_name, "a ROS node name ([A-Za-z_][A-Za-z0-9_]*)")
        out += ["-r", f"__node:={node_name}"]
    if namespace is not None:
        if not namespace.startswith("/"):
            raise ConfigurationError("namespace", namespace, "an absolute namespace like '/ur5'")
        out += ["-r", f"__ns:={namespace}"]
    for path in params_files:
        if not Path(path).is_file():
            raise ConfigurationError("params_files", str(path), "an existing YAML parameter file")
        out += ["--params-file", str(path)]
    for name, value in (parameters or {}).items():
        if not re.match(r"^[A-Za-z_][A-Za-z0-9_.]*$", name):
            raise ConfigurationError("parameters", name, "a ROS parameter name")
        out += ["-p", f"{name}:={format_parameter_value(value)}"]
    for source, target in (remappings or {}).items():
        out += ["-r", f"{source}:={target}"]
    if log_level is not None:
        out += ["--log-level", log_level]
    return ["--ros-args", *out] if out else []


def write_params_file(path: str | Path, parameters: Mapping[str, Mapping[str, object]]) -> Path:
    """Write a ROS 2 parameter file ``{node: {ros__parameters: {...}}}`` and return its path.

    Args:
        path: file to write (parents created).
        parameters: node name (or ``/**`` for every node) -> parameter name -> value.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {node: {"ros__parameters": dict(params)} for node, params in parameters.items()}
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def child_processes(pid: int) -> dict[int, list[str]]:
    """The live children of process ``pid``: {child pid: its argv}, read from /proc (a
    process that ends while it is read is left out)."""
    out: dict[int, list[str]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            if ppid != pid:
                continue
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                out[int(entry)] = [arg.decode(errors="replace") for arg in f.read().split(b"\0") if arg]
        except (OSError, ValueError, IndexError):
            continue
    return out


def node_children(pid: int, names: Iterable[str]) -> dict[str, int]:
    """The node processes ``pid`` started: {executable name: pid} for the children whose
    program (first or second argument, the interpreter's script) is one of ``names``."""
    wanted = set(names)
    out: dict[str, int] = {}
    for child, argv in child_processes(pid).items():
        for arg in argv[:2]:
            if os.path.basename(arg) in wanted:
                out[os.path.basename(arg)] = child
    return out


def pid_alive(pid: int) -> bool:
    """Whether ``pid`` is a live process (not gone, not a zombie), from /proc."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def read_peak_rss_mb(pid: int) -> float | None:
    """Peak resident set size [MiB] of live process ``pid`` (VmHWM of /proc/<pid>/status).

    Returns None when the process is gone or a zombie (no VmHWM line).
    """
    try:
        with open(f"/proc/{pid}/status", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0  # the kernel reports kB (KiB)
    except (OSError, ValueError, IndexError):
        return None
    return None


class NodeProcess:
    """One node executable run as its own process (see the module doc).

    Args:
        executable: console script name (e.g. ``bag_recorder``) or a path.
        domain: the run's domain lease; sets the child's environment and keeps the
            domain reserved while the child lives.
        log_dir: directory of ``<label>.stdout.log`` and ``<label>.stderr.log``.
        label: name of this process in logs and file names (default: node name or executable).
        node_name, namespace, params_files, parameters, remappings, log_level: ``--ros-args``.
        args: arguments placed before ``--ros-args``.
        prefix: install prefix holding ``lib/ur5_smfc/<executable>``.
        extra_env: additional environment variables (not the isolation ones).
        transport: the DDS transport of the process (``udp`` or ``default``,
            :data:`~ur5_smfc.launch.environment.DDS_TRANSPORTS`); None: as this process's
            environment chooses (``UR5_SMFC_DDS_TRANSPORT``, ``udp`` when unset).
        cpus: CPUs the process (and every thread it starts) may run on; None: any.
        realtime_priority: SCHED_FIFO priority (1-99) of the process and its threads, as
            ros2_control gives its control loop; None: the normal scheduler. Needs root or
            CAP_SYS_NICE: where refused, the process runs with the normal scheduler and
            ``realtime_refused`` says so.
    """

    def __init__(
        self,
        executable: str,
        *,
        domain: DomainLease,
        log_dir: str | Path,
        label: str | None = None,
        node_name: str | None = None,
        namespace: str | None = None,
        params_files: Sequence[str | Path] = (),
        parameters: Mapping[str, object] | None = None,
        remappings: Mapping[str, str] | None = None,
        log_level: str | None = None,
        args: Sequence[str] = (),
        prefix: Path | None = None,
        extra_env: Mapping[str, str] | None = None,
        cpus: Iterable[int] | None = None,
        realtime_priority: int | None = None,
        transport: str | None = None,
    ) -> None:
        self.executable = resolve_executable(executable, prefix=prefix)
        self.cpus = None if cpus is None else frozenset(int(c) for c in cpus)
        if realtime_priority is not None and not 1 <= int(realtime_priority) <= 99:
            raise ConfigurationError("realtime_priority", realtime_priority, "a SCHED_FIFO priority in 1..99")
        self.realtime_priority = realtime_priority
        self.realtime_refused = False
        self.label = label or node_name or self.executable.name
        if not re.match(r"^[A-Za-z0-9_.-]+$", self.label):
            raise ConfigurationError("label", self.label, "letters, digits, '_', '.', '-'")
        self.domain = domain
        self.command: list[str] = [
            str(self.executable),
            *args,
            *ros_arguments(
                node_name=node_name,
                namespace=namespace,
                params_files=params_files,
                parameters=parameters,
                remappings=remappings,
                log_level=log_level,
            ),
        ]
        base = None if transport is None else {**os.environ, TRANSPORT_VARIABLE: transport}
        self.env = domain.environment(base=base, extra=extra_env)
        self.log_dir = Path(log_dir)
        self.stdout_path = self.log_dir / f"{self.label}.stdout.log"
        self.stderr_path = self.log_dir / f"{self.label}.stderr.log"
        self.ended_by: str | None = None
        """How the process ended: ``exited`` on its own, or the signal that ended it."""
        self._popen: subprocess.Popen[bytes] | None = None
        self._logs: list[IO[bytes]] = []
        self._peak_rss_mb: float | None = None
        self._started_s: float | None = None

    # -------------------------------------------------------------- state
    @property
    def pid(self) -> int:
        """The PID of the started process.

        Raises:
            LaunchError: not started.
        """
        if self._popen is None:
            raise LaunchError(f"{self.label}: not started")
        return self._popen.pid

    @property
    def returncode(self) -> int | None:
        """Exit code once the process has ended (negative: killed by that signal), else None."""
        if self._popen is None:
            return None
        return self._popen.poll()

    def is_alive(self) -> bool:
        """Whether the process was started and has not ended."""
        return self._popen is not None and self._popen.poll() is None

    @property
    def uptime_s(self) -> float:
        """Wall time [s] since start (0 if not started)."""
        return 0.0 if self._started_s is None else time.monotonic() - self._started_s

    def sample_peak_rss(self) -> float | None:
        """Read the peak RSS [MiB] now (while alive) and return the largest seen so far."""
        if self.is_alive():
            value = read_peak_rss_mb(self.pid)
            if value is not None:
                self._peak_rss_mb = max(value, self._peak_rss_mb or 0.0)
        return self._peak_rss_mb

    @property
    def peak_rss_mb(self) -> float | None:
        """Peak RSS [MiB] (VmHWM) as last sampled; :meth:`stop` samples just before stopping.

        None if it was never sampled while the process was alive.
        """
        return self._peak_rss_mb

    def log_tail(self, lines: int = 20) -> str:
        """The last ``lines`` lines of stderr (then stdout) for error messages."""
        parts = []
        for path in (self.stderr_path, self.stdout_path):
            try:
                text = path.read_text(errors="replace").splitlines()[-lines:]
            except OSError:
                continue
            if text:
                parts.append(f"--- {path.name}\n" + "\n".join(text))
        return "\n".join(parts) or "(no output)"

    def check_running(self) -> None:
        """Raise if the process has ended (used while waiting for readiness).

        Raises:
            ProcessStartError: with the exit code and the end of its logs.
        """
        if self._popen is None:
            raise ProcessStartError(f"{self.label}: not started")
        code = self._popen.poll()
        if code is not None:
            raise ProcessStartError(
                f"{self.label} (pid {self._popen.pid}) exited with code {code} after "
                f"{self.uptime_s:.1f} s:\n{self.log_tail()}"
            )

    # -------------------------------------------------------------- start / stop
    def start(self) -> NodeProcess:
        """Start the process (logs truncated) and return self.

        Raises:
            ProcessStartError: started twice, or the OS refuses to start it.
        """
        if self._popen is not None:
            raise ProcessStartError(f"{self.label}: started twice")
        self.log_dir.mkdir(parents=True, exist_ok=True)
        out = self.stdout_path.open("wb")
        err = self.stderr_path.open("wb")
        self._logs = [out, err]
        try:
            self._popen = subprocess.Popen(
                self.command,
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=err,
                env=self.env,
                start_new_session=True,
                pass_fds=(self.domain.fileno(),),
                preexec_fn=self._pin if self.cpus is not None else None,
            )
        except OSError as error:
            self._close_logs()
            raise ProcessStartError(f"{self.label}: cannot start {self.command[0]}: {error}") from error
        self._started_s = time.monotonic()
        if self.realtime_priority is not None:
            try:  # before the interpreter has started any thread: they all inherit it
                os.sched_setscheduler(self._popen.pid, os.SCHED_FIFO, os.sched_param(self.realtime_priority))
            except (PermissionError, OSError):
                self.realtime_refused = True
        return self

    def _pin(self) -> None:
        """In the child, before exec: restrict it to ``cpus`` (threads inherit it)."""
        os.sched_setaffinity(0, self.cpus)

    def send_signal(self, signum: int) -> None:
        """Send ``signum`` to the process by PID (nothing if it has ended and been reaped)."""
        if self._popen is not None:
            self._popen.send_signal(signum)

    def wait(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` [s] for the process to end; return its exit code.

        Raises:
            LaunchError: not started, or still running at the deadline.
        """
        if self._popen is None:
            raise LaunchError(f"{self.label}: not started")
        try:
            code = self._popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise LaunchError(f"{self.label} (pid {self._popen.pid}) still running after {timeout_s:.1f} s") from None
        if self.ended_by is None:
            self.ended_by = "exited"
        self._close_logs()
        return code

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """End the process: SIGINT, then SIGTERM, then SIGKILL, waiting ``timeout_s`` [s] after
        each of the first two; return the exit code (None if it was never started).

        The peak RSS is sampled just before the first signal.

        Raises:
            LaunchError: the process survived SIGKILL (should not happen).
        """
        popen = self._popen
        if popen is None:
            return None
        if popen.poll() is None:
            self.sample_peak_rss()
            stages = ((signal.SIGINT, timeout_s), (signal.SIGTERM, timeout_s), (signal.SIGKILL, _KILL_WAIT_S))
            for signum, wait_s in stages:
                popen.send_signal(signum)
                try:
                    popen.wait(timeout=wait_s)
                except subprocess.TimeoutExpired:
                    continue
                self.ended_by = signal.Signals(signum).name
                break
            else:
                raise LaunchError(f"{self.label} (pid {popen.pid}) survived SIGKILL for {_KILL_WAIT_S} s")
        elif self.ended_by is None:
            self.ended_by = "exited"
        self._close_logs()
        return popen.returncode

    def note_stopped(self, ended_by: str) -> None:
        """Record how a stop from outside (:class:`GroupStop`) ended the process: the name of
        the signal whose stage it ended in, or ``exited`` (it had ended on its own); close
        its log files."""
        if self.ended_by is None:
            self.ended_by = ended_by
        self._close_logs()

    def _close_logs(self) -> None:
        for f in self._logs:
            f.close()
        self._logs = []

    def __enter__(self) -> NodeProcess:
        """Start the process if not started yet."""
        if self._popen is None:
            self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> Literal[False]:
        """Stop the process (on every way out of the block)."""
        self.stop()
        return False

    def __repr__(self) -> str:
        state = "not started" if self._popen is None else (
            f"pid {self._popen.pid} alive" if self.is_alive() else f"ended {self.returncode}"
        )
        return f"NodeProcess({self.label!r}, {state})"


def stop_all(processes: Iterable[NodeProcess], timeout_s: float = 5.0) -> dict[str, int | None]:
    """Stop ``processes`` in the given order, each even if stopping another failed.

    Returns:
        label -> exit code.

    Raises:
        LaunchError: the first failure, after every process was tried.
    """
    codes: dict[str, int | None] = {}
    first: LaunchError | None = None
    for process in processes:
        try:
            codes[process.label] = process.stop(timeout_s)
        except LaunchError as err:
            first = first or err
    if first is not None:
        raise first
    return codes


class Stoppable(Protocol):
    """What :class:`GroupStop` needs of a process (:class:`NodeProcess` has it)."""

    label: str

    @property
    def returncode(self) -> int | None:
        """Exit code once ended, else None."""

    def is_alive(self) -> bool:
        """Whether the process runs."""

    def send_signal(self, signum: int) -> None:
        """Send ``signum`` by PID."""

    def sample_peak_rss(self) -> float | None:
        """Sample the peak RSS while alive."""

    def note_stopped(self, ended_by: str) -> None:
        """Record how the stop ended it."""


class GroupStop:
    """Stop several processes at once: each stage of :data:`STOP_SIGNALS` goes to every
    process still alive at the same moment, and the stage ends when none is left or at its
    deadline, ``timeout_s`` after its signal (SIGKILL's: ``kill_wait_s``).

    So the stop takes as long as the slowest process's own shutdown, not the sum of them:
    at most ``2 timeout_s + kill_wait_s`` in all, whatever the number of processes.
    :meth:`begin` sends the first stage's signal only (call it as soon as the stop is
    decided); :meth:`finish` sends it if :meth:`begin` did not, then waits, escalating.
    A process is signalled once a stage and never again after it ended (by its PID,
    through :meth:`Stoppable.send_signal`).

    Args:
        processes: the processes, in any order (their labels name them in the result).
        timeout_s: deadline of the SIGINT and the SIGTERM stage [s], from its signal.
        kill_wait_s: deadline of the SIGKILL stage [s].
        clock: monotonic time [s] (injected in tests).
        sleep: waits ``seconds`` (injected in tests, together with ``clock``).
        poll_s: period of the checks whether the processes ended [s].

    Raises:
        ConfigurationError: a deadline or the poll period is not a positive number.
    """

    def __init__(
        self,
        processes: Iterable[Stoppable],
        timeout_s: float,
        *,
        kill_wait_s: float = _KILL_WAIT_S,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        poll_s: float = 0.005,
    ) -> None:
        for name, value in (("timeout_s", timeout_s), ("kill_wait_s", kill_wait_s), ("poll_s", poll_s)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 or math.isinf(value):
                raise ConfigurationError(name, value, "a positive, finite number of seconds")
        self.processes = list(processes)
        self.timeout_s = float(timeout_s)
        self.kill_wait_s = float(kill_wait_s)
        self._clock = clock
        self._sleep = sleep
        self._poll_s = float(poll_s)
        self.begun_at_s: float | None = None
        """Clock time [s] of the first stage's signal (None before :meth:`begin`)."""
        self.ended_by: dict[str, str] = {}
        """label -> ``exited`` (ended before the stop) or the signal of the stage it ended in."""
        self._signalled: list[Stoppable] = []

    def begin(self) -> None:
        """Send SIGINT to every process still alive (the peak RSS sampled first); idempotent."""
        if self.begun_at_s is not None:
            return
        self._signalled = []
        for process in self.processes:
            if process.is_alive():
                process.sample_peak_rss()
                self._signalled.append(process)
            else:
                self.ended_by[process.label] = "exited"
        self.begun_at_s = self._clock()
        for process in self._signalled:
            process.send_signal(STOP_SIGNALS[0])

    def finish(self) -> dict[str, int | None]:
        """Run the stop to its end (see the class doc); return label -> exit code.

        Raises:
            LaunchError: a process survived SIGKILL for ``kill_wait_s`` (should not happen).
        """
        self.begin()
        assert self.begun_at_s is not None
        alive = list(self._signalled)
        started = self.begun_at_s
        for stage, signum in enumerate(STOP_SIGNALS):
            if stage > 0:
                started = self._clock()
                for process in alive:
                    process.send_signal(signum)
            deadline = started + (self.kill_wait_s if signum == signal.SIGKILL else self.timeout_s)
            while True:
                for process in [p for p in alive if not p.is_alive()]:
                    alive.remove(process)
                    self.ended_by[process.label] = signum.name
                if not alive or self._clock() >= deadline:
                    break
                self._sleep(min(self._poll_s, max(0.0, deadline - self._clock())))
            if not alive:
                break
        if alive:
            names = ", ".join(p.label for p in alive)
            raise LaunchError(f"{names} survived SIGKILL for {self.kill_wait_s} s")
        for process in self.processes:
            process.note_stopped(self.ended_by[process.label])
        return {p.label: p.returncode for p in self.processes}
