"""A ROS domain id of the run's own, and the environment every spawned node gets.

Every process the project starts runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and
a ``ROS_DOMAIN_ID`` that no other run on the machine uses at the same time
(:func:`child_environment`), so parallel runs never hear each other. :func:`acquire_domain`
takes the first candidate id (:data:`DOMAIN_ID_RANGE`, 1 to 100, from a random start) on
which it gets an exclusive, non-blocking ``flock`` of ``<id>.lock`` in
:data:`DEFAULT_LOCK_DIR`; the lock lives as long as the :class:`DomainLease` or any process
that inherited its descriptor, and the kernel drops it with the last holder, so a crash
leaves nothing to clean up.

The DDS transport: :func:`child_environment` also points Fast DDS at a profile under which a
node takes user data on UDP loopback only, not through shared-memory ports that a killed
peer can leave locked for 1 s (``UR5_SMFC_DDS_TRANSPORT``; ``docs/faults.md``). See
``docs/orchestration.md`` (why this range, what the environment drops).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import tempfile
from collections.abc import Iterable, Mapping, MutableMapping
from pathlib import Path
from types import TracebackType
from typing import Literal

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.launch.errors import DomainUnavailableError

__all__ = [
    "DDS_TRANSPORTS",
    "DEFAULT_LOCK_DIR",
    "DOMAIN_ID_RANGE",
    "FASTDDS_PROFILE_VARIABLES",
    "FASTDDS_DEFAULT_PROFILE_XML",
    "FASTDDS_UDP_PROFILE_XML",
    "ISOLATION_VARIABLES",
    "MAX_DOMAIN_ID",
    "TRANSPORT_VARIABLE",
    "WRITER_HEARTBEAT_PERIOD_S",
    "DomainLease",
    "acquire_domain",
    "apply_transport",
    "attach_lines",
    "child_environment",
    "dds_transport",
    "domain_id_argument",
    "fastdds_profile_path",
    "transport_variables",
]

DOMAIN_ID_RANGE: range = range(1, 101)
"""Candidate ROS domain ids of :func:`acquire_domain` (1 to 100)."""

DEFAULT_LOCK_DIR: Path = Path(tempfile.gettempdir()) / "ur5_smfc-ros-domains"
"""Directory of the per-domain lock files."""

ISOLATION_VARIABLES: tuple[str, ...] = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")
"""Variables :func:`child_environment` owns; ``extra`` may not override them."""

MAX_DOMAIN_ID = 232
"""Fast DDS: the highest ROS domain id whose ports fit below 65535 on Linux."""
_MAX_DOMAIN_ID = MAX_DOMAIN_ID

TRANSPORT_VARIABLE = "UR5_SMFC_DDS_TRANSPORT"
"""Variable of the orchestrating environment choosing the nodes' DDS transport (:data:`DDS_TRANSPORTS`)."""

DDS_TRANSPORTS: tuple[str, ...] = ("udp", "default")
"""``udp`` (the default): every node takes user data on UDP loopback only (the profile
:data:`FASTDDS_UDP_PROFILE_XML`); ``default``: Fast DDS as rmw_fastrtps configures it (with
loopback discovery: shared memory and UDP; :data:`FASTDDS_DEFAULT_PROFILE_XML`), or the
profile the environment names if it names one of its own. Both profiles set the writers'
heartbeat period (:data:`WRITER_HEARTBEAT_PERIOD_S`)."""

FASTDDS_PROFILE_VARIABLES: tuple[str, ...] = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
"""Where Fast DDS looks for its XML profiles: 2.x (Jazzy) reads the first, 3.x the second."""

WRITER_HEARTBEAT_PERIOD_S = 0.1
"""Heartbeat period of every reliable writer [s] (Fast DDS's default: 3 s). A reader
acknowledges what it holds when a heartbeat asks, so a node waiting at shutdown until its
readers hold every message (``wait_for_all_acked``) waited for the next heartbeat: 1.1 to
2.9 s here with the default, so its 1 s wait ran out even with every reader alive; about
50 ms with 0.1 s. A lost sample is also repaired after at most this long."""

_WRITER_PROFILE_XML = f"""\
    <!-- every reliable writer asks its readers for acknowledgements every
         {WRITER_HEARTBEAT_PERIOD_S:g} s (Fast DDS's default: 3 s): acknowledged messages are
         known within that, and a lost one repaired (ur5_smfc.launch.environment) -->
    <data_writer profile_name="ur5_smfc_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>{int(round(WRITER_HEARTBEAT_PERIOD_S * 1e9))}</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
"""

FASTDDS_UDP_PROFILE_XML = f"""\
<?xml version="1.0" encoding="UTF-8"?>
<!-- ur5_smfc: every participant takes user data on UDP loopback only (docs/faults.md).
     rmw_fastrtps adds the shared-memory transport whatever a profile says when
     ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, but a participant announces, and so is sent
     to, only the locators listed here: no peer pushes into a shared-memory port of ours,
     whose interprocess mutex a peer killed while holding it would leave locked for the
     lock timeout (1 s) and with it every stream through that port. Discovery is unchanged
     (UDP, loopback peers). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="ur5_smfc_udp_loopback" is_default_profile="true">
      <rtps>
        <defaultUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </defaultUnicastLocatorList>
      </rtps>
    </participant>
{_WRITER_PROFILE_XML}  </profiles>
</dds>
"""
"""The Fast DDS profile of the ``udp`` transport (a default participant profile, and the
writers' heartbeat period :data:`WRITER_HEARTBEAT_PERIOD_S`)."""

FASTDDS_DEFAULT_PROFILE_XML = f"""\
<?xml version="1.0" encoding="UTF-8"?>
<!-- ur5_smfc: the default transport (shared memory and UDP, as rmw_fastrtps sets it up);
     only the writers' heartbeat period is the project's. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
{_WRITER_PROFILE_XML}  </profiles>
</dds>
"""
"""The Fast DDS profile of the ``default`` transport: the writers' heartbeat period only."""

_PROFILES: dict[str, tuple[str, str]] = {
    "udp": ("fastdds_udp_loopback.xml", FASTDDS_UDP_PROFILE_XML),
    "default": ("fastdds_default.xml", FASTDDS_DEFAULT_PROFILE_XML),
}


class DomainLease:
    """A ROS domain id reserved for one run (an exclusive flock, see the module doc).

    Obtain one with :func:`acquire_domain`; release it with :meth:`release` or by
    leaving its ``with`` block.

    Attributes:
        domain_id: the reserved ROS domain id.
        lock_path: the lock file held.
    """

    def __init__(self, domain_id: int, fd: int, lock_path: Path) -> None:
        self.domain_id = domain_id
        self.lock_path = lock_path
        self._fd: int | None = fd

    @property
    def held(self) -> bool:
        """Whether this lease still holds its lock."""
        return self._fd is not None

    def fileno(self) -> int:
        """The locked file descriptor (pass it to children to extend the reservation).

        Raises:
            DomainUnavailableError: the lease was released.
        """
        if self._fd is None:
            raise DomainUnavailableError(f"the lease of ROS domain {self.domain_id} was released")
        return self._fd

    def environment(
        self, base: Mapping[str, str] | None = None, extra: Mapping[str, str] | None = None
    ) -> dict[str, str]:
        """The child environment for this domain (see :func:`child_environment`)."""
        return child_environment(self.domain_id, base=base, extra=extra)

    def release(self) -> None:
        """Release the lock (idempotent); children that inherited it keep it until they exit."""
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)

    def __enter__(self) -> DomainLease:
        """Return the lease itself."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> Literal[False]:
        """Release the lease."""
        self.release()
        return False

    def __repr__(self) -> str:
        state = "held" if self.held else "released"
        return f"DomainLease(domain_id={self.domain_id}, {state})"


def _ensure_lock_dir(lock_dir: Path) -> None:
    try:
        lock_dir.mkdir(parents=True)
    except FileExistsError:
        return
    # Shared by every user of the machine: world-writable with the sticky bit, like /tmp.
    os.chmod(lock_dir, 0o1777)


def _try_lock(path: Path) -> int | None:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CREAT | os.O_CLOEXEC, 0o666)
    except OSError:
        return None  # another user's file we may not open, for instance
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def acquire_domain(
    *,
    candidates: Iterable[int] = DOMAIN_ID_RANGE,
    lock_dir: Path = DEFAULT_LOCK_DIR,
    rng: random.Random | None = None,
) -> DomainLease:
    """Reserve a free ROS domain id among ``candidates`` (see the module doc).

    Args:
        candidates: ids to try, each in 0..232.
        lock_dir: directory of the lock files (created world-writable if missing).
        rng: source of the random starting point (default: a fresh OS-seeded one).

    Raises:
        ConfigurationError: an id out of range, or no candidates.
        DomainUnavailableError: every candidate is taken.
    """
    ids = list(candidates)
    if not ids:
        raise ConfigurationError("candidates", ids, "at least one ROS domain id")
    for domain_id in ids:
        if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= _MAX_DOMAIN_ID:
            raise ConfigurationError("candidates", domain_id, f"integer ROS domain ids in 0..{_MAX_DOMAIN_ID}")
    _ensure_lock_dir(lock_dir)
    start = (rng or random.Random()).randrange(len(ids))
    for domain_id in ids[start:] + ids[:start]:
        path = lock_dir / f"{domain_id}.lock"
        fd = _try_lock(path)
        if fd is not None:
            return DomainLease(domain_id, fd, path)
    raise DomainUnavailableError(
        f"all {len(ids)} candidate ROS domain ids are reserved by other runs (locks in {lock_dir})"
    )


def fastdds_profile_path(directory: Path = DEFAULT_LOCK_DIR, transport: str = "udp") -> Path:
    """The file holding the profile of ``transport`` (:data:`FASTDDS_UDP_PROFILE_XML`,
    :data:`FASTDDS_DEFAULT_PROFILE_XML`) in ``directory``, written (atomically, by rename)
    when missing or different; created world-readable, as the lock directory is shared by
    the machine's users.

    Raises:
        ConfigurationError: ``transport`` not in :data:`DDS_TRANSPORTS`.
    """
    if transport not in _PROFILES:
        raise ConfigurationError("transport", transport, " or ".join(DDS_TRANSPORTS))
    name, text = _PROFILES[transport]
    _ensure_lock_dir(directory)
    path = directory / name
    try:
        if path.read_text() == text:
            return path
    except OSError:
        pass
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".fastdds_", suffix=".xml")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def domain_id_argument(text: str) -> int:
    """An argparse ``type`` for ``--domain-id``: an integer ROS domain id in 0..:data:`MAX_DOMAIN_ID`.

    Raises:
        argparse.ArgumentTypeError: not an integer, or out of range.
    """
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise argparse.ArgumentTypeError(f"{value} is not a ROS domain id in 0..{MAX_DOMAIN_ID}")
    return value


def dds_transport(base: Mapping[str, str] | None = None) -> str:
    """The transport :data:`TRANSPORT_VARIABLE` chooses in ``base`` (default: this process's
    environment); ``udp`` when it is unset or empty.

    Raises:
        ConfigurationError: a value not in :data:`DDS_TRANSPORTS`.
    """
    value = (os.environ if base is None else base).get(TRANSPORT_VARIABLE) or "udp"
    if value not in DDS_TRANSPORTS:
        raise ConfigurationError(TRANSPORT_VARIABLE, value, " or ".join(DDS_TRANSPORTS))
    return value


def transport_variables(transport: str, directory: Path = DEFAULT_LOCK_DIR) -> dict[str, str]:
    """The variables that give a process ``transport``: both profile variables naming
    :func:`fastdds_profile_path` of that transport. ``export`` them in a shell to start nodes
    by hand as the project's processes run (``python -m ur5_smfc.launch.environment``).

    Raises:
        ConfigurationError: ``transport`` not in :data:`DDS_TRANSPORTS`.
    """
    path = str(fastdds_profile_path(directory, transport))
    return {name: path for name in FASTDDS_PROFILE_VARIABLES}


def apply_transport(environ: MutableMapping[str, str] | None = None) -> str:
    """Give this process (``environ``, default ``os.environ``) the DDS transport of the run's
    nodes, as :func:`child_environment` gives it to them; an orchestrator or a test that talks
    DDS with the nodes calls it before its first participant is created (Fast DDS reads its
    profile once a process). Returns the transport.

    Raises:
        ConfigurationError: an unknown transport in :data:`TRANSPORT_VARIABLE`.
    """
    env = os.environ if environ is None else environ
    transport = dds_transport(env)
    _set_transport(env, transport)
    return transport


def _set_transport(env: MutableMapping[str, str], transport: str) -> None:
    """``udp``: name its profile, whatever ``env`` named; ``default``: name its profile,
    unless ``env`` names a profile of its own (not the project's), which is kept."""
    ours = {str(fastdds_profile_path(DEFAULT_LOCK_DIR, t)) for t in DDS_TRANSPORTS}
    if transport == "default" and any(env.get(name) and env[name] not in ours for name in FASTDDS_PROFILE_VARIABLES):
        for name in FASTDDS_PROFILE_VARIABLES:
            if env.get(name) in ours:
                del env[name]
        return
    env.update(transport_variables(transport))


def child_environment(
    domain_id: int, *, base: Mapping[str, str] | None = None, extra: Mapping[str, str] | None = None
) -> dict[str, str]:
    """The environment of a process of the run on ROS domain ``domain_id``.

    Starts from ``base`` (default: this process's environment), sets ``ROS_DOMAIN_ID`` and
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, drops ``ROS_STATIC_PEERS`` (peers outside
    the run) and the deprecated ``ROS_LOCALHOST_ONLY``, sets the DDS transport that
    ``base``'s :data:`TRANSPORT_VARIABLE` chooses (:func:`transport_variables`; ``udp``
    replaces any Fast DDS profile ``base`` names, as the domain id replaces ``base``'s;
    ``default`` drops the project's profile and keeps any other),
    makes Python and rcutils output plain and unbuffered for log files, then applies ``extra``.

    Raises:
        ConfigurationError: ``domain_id`` out of range, ``extra`` overrides an isolation
            variable, or an unknown transport.
    """
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= _MAX_DOMAIN_ID:
        raise ConfigurationError("domain_id", domain_id, f"an integer ROS domain id in 0..{_MAX_DOMAIN_ID}")
    env = dict(os.environ if base is None else base)
    for name in ("ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"):
        env.pop(name, None)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    _set_transport(env, dds_transport(env))
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    for key, value in (extra or {}).items():
        if key in ISOLATION_VARIABLES and value != env[key]:
            raise ConfigurationError(f"extra[{key}]", value, "no override of the run's isolation variables")
        env[str(key)] = str(value)
    return env


def attach_lines(domain_id: int, transport: str) -> list[str]:
    """The shell lines that put another shell's ROS processes on a run's domain, with loopback
    discovery and the nodes' DDS transport (the project's Fast DDS profile, through this
    module's ``python -m`` output): what ``scripts/run_stack.py`` prints.

    Raises:
        ConfigurationError: ``domain_id`` out of range or an unknown transport.
    """
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= _MAX_DOMAIN_ID:
        raise ConfigurationError("domain_id", domain_id, f"an integer ROS domain id in 0..{_MAX_DOMAIN_ID}")
    if transport not in DDS_TRANSPORTS:
        raise ConfigurationError("transport", transport, " or ".join(DDS_TRANSPORTS))
    return [
        f"export ROS_DOMAIN_ID={domain_id}",
        "export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST",
        f"export {TRANSPORT_VARIABLE}={transport}",
        'eval "$(python -m ur5_smfc.launch.environment)"',
    ]


if __name__ == "__main__":
    # `eval "$(python -m ur5_smfc.launch.environment)"`: this shell's nodes get the transport
    # of the project's own processes (docs/faults.md).
    for _name, _value in transport_variables(dds_transport()).items():
        print(f"export {_name}={_value}")
