"""A multi-node Ray cluster on this one machine, listening on 127.0.0.1 only: the cluster
recipe of docs/sweeps.md (a head, nodes joining it, drivers with ``--address``) without a
second machine, for the tests and benchmarks of node loss.

Each node is Ray's own test node (:class:`ray.cluster_utils.Cluster`): a raylet and its
helpers, children of this process, sharing one temp folder. Hygiene as for
:class:`~collabmarl.sweep.ray_executor.RaySession`: the temp folder is a fresh
``/tmp/collab-ray-*``, removed at shutdown; no dashboard; usage stats off; workers at nice 0;
a 100 MiB object store per node; the per-process token in ``RAY_AUTH_TOKEN``, nothing under
``$HOME``.

Loopback only: on Linux, Ray binds the machine's network address, and rewrites ``127.0.0.1``
given as a node or cluster address into it. With Ray's multi-node switch off, as on macOS and
Windows (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``), it keeps ``127.0.0.1``. The cluster turns the
switch off in this process and in the environment of everything it starts, for its lifetime;
:meth:`LoopbackCluster.driver_env` gives the environment for a driver process of its own.

:func:`wait_for` is how the tests and benchmarks that drive a sweep from outside (a cluster's,
or a driver process's) wait for it to reach the point where they act.
"""

from __future__ import annotations

import os
import shutil
import signal
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar

from collabmarl.sweep.ray_executor import (
    LOOPBACK,
    LOOPBACK_SWITCH,
    OBJECT_STORE_BYTES,
    EnvPatch,
    fresh_temp_dir,
    token_auth,
    token_env,
)
from collabmarl.sweep.status import proc_stat

__all__ = ["LoopbackCluster", "LOOPBACK", "wait_for"]


class LoopbackCluster:
    """A Ray head, and nodes added with :meth:`add_node`, all on 127.0.0.1.

    Args:
        head_cpus: CPUs of the head node.
        temp_root: where the short temp folder goes.
    """

    def __init__(self, head_cpus: int = 1, *, temp_root: str = "/tmp"):
        self.head_cpus = head_cpus
        self.temp_root = temp_root
        self.temp_dir: Path | None = None
        self.cluster: Any = None
        self._env = EnvPatch()
        self._switch: bool | None = None

    @property
    def address(self) -> str:
        """The head's GCS address, ``127.0.0.1:PORT``: what ``--address`` takes."""
        return str(self.cluster.address)

    @property
    def head(self) -> Any:
        return self.cluster.head_node

    def start(self) -> LoopbackCluster:
        import ray._private.ray_constants as constants
        import ray._private.utils
        from ray.cluster_utils import Cluster

        self.temp_dir = fresh_temp_dir(self.temp_root)
        for key, value in self.driver_env(inherit=False).items():
            self._env.set(key, value)
        self._switch = constants.ENABLE_RAY_CLUSTER
        constants.ENABLE_RAY_CLUSTER = False  # read by services.get_node_ip_address
        write_address = ray._private.utils.write_ray_address
        # Cluster records its address in /tmp/ray/ray_current_cluster, for `ray.init("auto")`;
        # nothing here needs it.
        ray._private.utils.write_ray_address = lambda *args, **kwargs: None
        try:
            self.cluster = Cluster(
                initialize_head=True,
                head_node_args={
                    **self._node_args(self.head_cpus),
                    "include_dashboard": False,
                    "temp_dir": str(self.temp_dir),
                },
                enable_token_auth=token_auth(),
            )
        except BaseException:
            self.shutdown()
            raise
        finally:
            ray._private.utils.write_ray_address = write_address
        return self

    def add_node(self, num_cpus: int = 1, resources: dict[str, float] | None = None) -> Any:
        """Start a node that joins the head; returns Ray's node object (``node_id``...)."""
        return self.cluster.add_node(**self._node_args(num_cpus), resources=resources or {})

    def kill_node(self, node: Any) -> None:
        """SIGKILL the node's raylet, as when its machine is lost; its workers die with it."""
        os.kill(self.raylet_pid(node), signal.SIGKILL)
        self.cluster.remove_node(node, allow_graceful=False)  # reaps it and forgets it

    @staticmethod
    def raylet_pid(node: Any) -> int:
        return int(node.all_processes["raylet"][0].process.pid)

    def node_of(self, pid: int) -> Any | None:
        """The node whose raylet started process ``pid`` (a Ray worker), or None."""
        raylets = {self.raylet_pid(n): n for n in self.nodes()}
        while pid > 1:
            if pid in raylets:
                return raylets[pid]
            fields = proc_stat(pid)
            if fields is None:
                return None
            pid = int(fields[1])
        return None

    def nodes(self) -> list[Any]:
        return [self.cluster.head_node, *self.cluster.worker_nodes]

    def driver_env(self, *, inherit: bool = True) -> dict[str, str]:
        """The environment of a driver of this cluster (``collab benchmark run --address``):
        loopback, usage stats off, workers at nice 0, and this process's token."""
        env = dict(os.environ) if inherit else {}
        env.update(
            {LOOPBACK_SWITCH: "0", "RAY_USAGE_STATS_ENABLED": "0", "RAY_worker_niceness": "0"}
        )
        env.update(token_env())
        env.pop("RAY_ADDRESS", None)
        return env

    def shutdown(self) -> None:
        """Stop every node, and undo what :meth:`start` changed in this process."""
        if self.cluster is not None:
            try:
                self.cluster.shutdown()
            finally:
                self.cluster = None
        if self._switch is not None:
            import ray._private.ray_constants as constants

            constants.ENABLE_RAY_CLUSTER = self._switch
            self._switch = None
        if self.temp_dir is not None:
            shutil.rmtree(self.temp_dir, ignore_errors=True)
            self.temp_dir = None
        self._env.restore()

    def _node_args(self, num_cpus: int) -> dict[str, Any]:
        return {
            "num_cpus": num_cpus,
            "num_gpus": 0,
            "node_ip_address": LOOPBACK,
            "object_store_memory": OBJECT_STORE_BYTES,
        }

    def __enter__(self) -> LoopbackCluster:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.shutdown()


T = TypeVar("T")


def wait_for(predicate: Callable[[], T], timeout: float, what: str) -> T:
    """Poll ``predicate`` every 0.1 s until it returns something true, and return that: how
    the tests and benchmarks wait for a sweep they drive from outside to reach a point.

    Raises:
        TimeoutError: naming ``what``, when ``timeout`` seconds pass first.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if value := predicate():
            return value
        time.sleep(0.1)
    raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
