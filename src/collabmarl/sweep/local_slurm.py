"""A single-node Slurm on this machine, in a network namespace of its own: the tests' and
benchmarks' real cluster for ``collab benchmark run --executor slurm``.

It runs Debian's ``slurm-wlm`` and ``munge`` as they come: munged, slurmctld and slurmd, with
their config, key, state, logs and pid files in one folder. Their sockets and slurmd's spool
(where each job step makes its socket, ``<spool>/<node>_<job>.<step>``) go under a short folder
of :data:`RUNTIME`, :attr:`NamespacedSlurm.runtime`, removed at stop: a Unix socket's path has at
most 107 bytes, and a job cannot launch when its step's socket does not fit (slurmd logs "Unix
socket path ... is too long" and Slurm holds the job, "launch failed requeued held"). Under a
deep folder, such as a test's, the spool's sockets did not fit. As root, with
``proctrack/linuxproc``, ``task/none``, ``select/cons_tres`` and accounting off, a job runs end
to end; ``KillWait`` is long enough for a run to checkpoint its iteration after a SIGTERM.

**Network.** slurmctld listens on 0.0.0.0 whatever ``SlurmctldAddr`` and
``CommunicationParameters=NoInAddrAny`` say (slurmd obeys them). So the daemons, and every
client that talks to them (the driver, ``scontrol``, ``scancel``), run in a network namespace
made for the cluster, whose only interface is loopback: nothing they open can be reached from
outside it, nor reach out. Its loopback also holds a documentation-range address
(:data:`NAMESPACE_ADDRESS`, RFC 5737), without which slurmctld does not start ("Unable to
resolve (null)": it wants an address that is not 127.0.0.1). Clients run under
``nsenter --net`` (:meth:`NamespacedSlurm.command`), which, unlike ``ip netns exec``, leaves
``/sys`` as it is: slurmd needs ``/sys/fs/cgroup``.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

from collabmarl.errors import CollabError
from collabmarl.sweep.local_cluster import wait_for

__all__ = ["NamespacedSlurm", "NAMESPACE_ADDRESS", "PROGRAMS"]

NAMESPACE_ADDRESS = "198.51.100.1/32"
PROGRAMS = ("munged", "slurmctld", "slurmd", "sbatch", "squeue", "scontrol", "ip", "nsenter")
DAEMONS = ("slurmd", "slurmctld", "munged")
"""In the order they are stopped."""
RUNTIME = Path("/run")
"""Where each cluster's folder for sockets and spool goes (root's, as the cluster is)."""


class NamespacedSlurm:
    """munged, slurmctld and slurmd in a fresh network namespace, configured under ``folder``.

    Args:
        folder: where its config, key, state and logs go (created; kept after stop, for the
            logs).
        cpus: CPUs of its one node.
        memory_mb: memory of the node; each CPU a job asks for comes with
            ``memory_mb / cpus`` of it.
        kill_wait_s: Slurm's ``KillWait``: how long a job gets between SIGTERM and SIGKILL.
        partition: the name of its one partition.
    """

    def __init__(
        self,
        folder: str | Path,
        *,
        cpus: int = 2,
        memory_mb: int = 4000,
        kill_wait_s: int = 120,
        partition: str = "debug",
    ):
        self.folder = Path(folder).resolve()
        self.cpus = cpus
        self.memory_mb = memory_mb
        self.kill_wait_s = kill_wait_s
        self.partition = partition
        self.namespace = f"collab-slurm-{secrets.token_hex(4)}"
        self.runtime = RUNTIME / self.namespace
        """Its sockets and slurmd's spool: a short path, whatever ``folder`` is."""
        self.started = False

    @property
    def conf(self) -> Path:
        return self.folder / "slurm.conf"

    def env(self) -> dict[str, str]:
        """This process's environment with ``SLURM_CONF`` pointing at the cluster's config."""
        return {**os.environ, "SLURM_CONF": str(self.conf)}

    def command(self, args: list[str]) -> list[str]:
        """``args`` run inside the cluster's network namespace."""
        return ["nsenter", f"--net=/run/netns/{self.namespace}", *args]

    def run(self, args: list[str], **kwargs: Any) -> subprocess.CompletedProcess[str]:
        """A client command (``scontrol``, ``squeue``, ...) in the namespace, output captured."""
        return subprocess.run(
            self.command(args), env=self.env(), capture_output=True, text=True, **kwargs
        )

    def start(self, timeout_s: float = 60.0) -> NamespacedSlurm:
        missing = [p for p in PROGRAMS if shutil.which(p) is None]
        if missing:
            raise CollabError(
                f"a local Slurm needs {', '.join(missing)}, not found on PATH; install Debian's "
                "slurm-wlm and munge (apt-get install slurm-wlm munge)."
            )
        if os.geteuid() != 0:
            raise CollabError("a local Slurm in its own network namespace needs root.")
        for sub in ("state", "log"):
            (self.folder / sub).mkdir(parents=True, exist_ok=True)
        key = self.folder / "munge.key"
        key.write_bytes(secrets.token_bytes(1024))
        key.chmod(0o400)
        self.conf.write_text(self._config())
        _check(["ip", "netns", "add", self.namespace])
        self.started = True
        try:
            (self.runtime / "spool").mkdir(mode=0o700, parents=True)
            _check(["ip", "netns", "exec", self.namespace, "ip", "link", "set", "lo", "up"])
            _check(["ip", "netns", "exec", self.namespace, "ip", "addr", "add",
                    NAMESPACE_ADDRESS, "dev", "lo"])  # fmt: skip
            f = self.folder
            _check(self.command([
                "munged", f"--key-file={key}", f"--socket={self.runtime / 'munge.sock'}",
                f"--pid-file={f / 'munged.pid'}", f"--log-file={f / 'log' / 'munged.log'}",
                f"--seed-file={f / 'munge.seed'}", "--force",
            ]), env=self.env())  # fmt: skip
            _check(self.command(["slurmctld"]), env=self.env())
            self._wait(lambda: self.run(["scontrol", "ping"]).returncode == 0, timeout_s,
                       "slurmctld to answer", "slurmctld.log")  # fmt: skip
            _check(self.command(["slurmd"]), env=self.env())
            self._wait(self._idle, timeout_s, "the node to be idle", "slurmd.log")
        except BaseException:
            self.stop()
            raise
        return self

    def daemon_pids(self) -> dict[str, int]:
        """The running daemons: name -> pid (from their pid files)."""
        pids = {}
        for name in DAEMONS:
            try:
                pid = int((self.folder / f"{name}.pid").read_text().split()[0])
            except (OSError, ValueError, IndexError):
                continue
            if Path(f"/proc/{pid}").exists():
                pids[name] = pid
        return pids

    def stop_daemon(self, name: str, timeout_s: float = 30.0) -> None:
        """SIGTERM one daemon and wait for it to exit (SIGKILL after ``timeout_s``)."""
        pid = self.daemon_pids().get(name)
        if pid is None:
            return
        os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + timeout_s
        while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        if Path(f"/proc/{pid}").exists():
            os.kill(pid, signal.SIGKILL)

    def stop(self) -> None:
        """Cancel what is queued, stop the daemons, delete the namespace and the folder of
        sockets and spool."""
        if not self.started:
            return
        self.run(["scancel", "--full", "--state=PENDING,RUNNING", "--user=root"], timeout=30)
        for name in DAEMONS:
            self.stop_daemon(name)
        subprocess.run(["ip", "netns", "del", self.namespace], capture_output=True)
        shutil.rmtree(self.runtime, ignore_errors=True)
        self.started = False

    def _wait(self, predicate: Callable[[], bool], timeout_s: float, what: str, log: str) -> None:
        """:func:`~collabmarl.sweep.local_cluster.wait_for`, quoting the daemon's log."""
        try:
            wait_for(predicate, timeout_s, what)
        except TimeoutError as err:
            path = self.folder / "log" / log
            tail = path.read_text()[-2000:] if path.is_file() else "(no log)"
            raise CollabError(f"{err}; {path}:\n{tail}") from None

    def _idle(self) -> bool:
        out = self.run(["sinfo", "-h", "-o", "%t"]).stdout.split()
        return out == ["idle"]

    def _config(self) -> str:
        f, host = self.folder, socket.gethostname()
        return f"""\
# A single-node Slurm for collab-marl's tests (collabmarl.sweep.local_slurm).
ClusterName=collab
SlurmctldHost={host}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket={self.runtime / "munge.sock"}
CredType=cred/munge
SlurmctldPort=6817
SlurmdPort=6818
SlurmctldAddr=127.0.0.1
CommunicationParameters=NoInAddrAny
StateSaveLocation={f / "state"}
SlurmdSpoolDir={self.runtime / "spool"}
SlurmctldPidFile={f / "slurmctld.pid"}
SlurmdPidFile={f / "slurmd.pid"}
SlurmctldLogFile={f / "log" / "slurmctld.log"}
SlurmdLogFile={f / "log" / "slurmd.log"}
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
KillWait={self.kill_wait_s}
MinJobAge=3600
DefMemPerCPU={self.memory_mb // self.cpus}
NodeName={host} NodeAddr=127.0.0.1 CPUs={self.cpus} RealMemory={self.memory_mb} State=UNKNOWN
PartitionName={self.partition} Nodes={host} Default=YES MaxTime=INFINITE State=UP
"""

    def __enter__(self) -> NamespacedSlurm:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


def _check(args: list[str], env: dict[str, str] | None = None) -> None:
    done = subprocess.run(args, capture_output=True, text=True, env=env, timeout=60)
    if done.returncode != 0:
        raise CollabError(f"{' '.join(args[:4])} failed: {(done.stderr or done.stdout).strip()}")
