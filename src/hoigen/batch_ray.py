"""The Ray backend of `hoigen batch` (`--ray auto|ADDRESS`): each job a Ray task of one CPU
running hoigen.batch.run_job on a node of the cluster, its row back to the driver as it finishes.

Tasks write their run folders themselves, so the batch folder and the jobs' inputs must lie on a
file system every node sees under the same path (one machine's cluster always does). The driver
checks that: a task that cannot see the folder, or whose files the driver then cannot find, is a
failed row saying so, never a silently missing run.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

from hoigen import __version__
from hoigen.errors import HoigenError
from hoigen.usertext import plain

INSTALL_HINT = "pip install 'hoigen[ray]'"
AUTO = "auto"
CONNECT_TIMEOUT_S = 5.0  # a head that does not accept a TCP connection in this time is not there
_SHARED_FS = ("--ray needs --out and the jobs' scenes on a file system every node shares, under the same "
              "path")


@dataclass(frozen=True)
class RayCluster:
    """The cluster a batch runs on. address: the head's GCS address; cpus / nodes: what it has
    now (alive nodes); owned: whether run_batch connected (and so disconnects at the end)."""

    address: str
    cpus: int
    nodes: int
    owned: bool

    def describe(self) -> str:
        return f"Ray cluster at {self.address}: {self.cpus} CPUs on {self.nodes} node{'s' * (self.nodes != 1)}"


def check_ray_option(spec: str) -> str:
    """`spec` (auto or HOST:PORT, optionally ray://HOST:PORT) stripped, once ray imports;
    HoigenError otherwise. Nothing is contacted yet."""
    spec = spec.strip()
    if spec != AUTO:
        _host_port(spec)
    try:
        import ray  # noqa: F401
    except ImportError:
        raise HoigenError(f"--ray needs the ray package, which is not installed; run {INSTALL_HINT}.") from None
    return spec


def _host_port(address: str) -> tuple[str, int]:
    """(host, port) of HOST:PORT or ray://HOST:PORT; HoigenError naming the form otherwise."""
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    host = host.strip("[]")  # [::1]:6379
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise HoigenError(f"--ray {plain(address, 80)!r} is not a Ray address; pass auto or the head's HOST:PORT "
                          "(e.g. 10.0.0.5:6379, what `ray start --head` printed).")
    return host, int(port)


def _check_reachable(address: str, what: str) -> None:
    """HoigenError unless something accepts a TCP connection at `address` within
    CONNECT_TIMEOUT_S (ray.init itself retries a dead address for minutes)."""
    host, port = _host_port(address)
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise HoigenError(f"no Ray cluster answers at {plain(address, 80)} ({what}: {reason}); start its head with "
                          f"`ray start --head --port {port}` there, or pass the address it printed.") from None


def _describe(ray, owned: bool) -> RayCluster:
    nodes = [n for n in ray.nodes() if n.get("Alive")]
    cpus = int(sum(n.get("Resources", {}).get("CPU", 0) for n in nodes))
    return RayCluster(ray.get_runtime_context().gcs_address, cpus, len(nodes), owned)


def _connect_error(err: Exception, spec: str, env: str, version: str) -> NoReturn:
    """Raise the HoigenError of ray.init's failure `err` to connect to `spec` (RAY_ADDRESS: env)."""
    if isinstance(err, ConnectionError) and spec == AUTO and not env:
        raise HoigenError("--ray auto found no Ray cluster (RAY_ADDRESS is not set and `ray start` started none on "
                          "this machine); start one with `ray start --head`, pass its HOST:PORT, or leave out --ray "
                          "to run here with --workers N.") from None
    address = spec if spec != AUTO else env
    raise HoigenError(f"cannot connect to the Ray cluster at {plain(address, 80)} ({type(err).__name__}: "
                      f"{plain(str(err), 200)}); pass the address `ray start --head` printed, on a cluster that "
                      f"runs ray {version} like this machine.") from None


@contextlib.contextmanager
def connect(spec: str) -> Iterator[RayCluster]:
    """Connect this process to the cluster of `spec` (checked by check_ray_option) for the
    duration of the block; HoigenError when there is none or it has no CPU. A process already
    connected (ray.init called before) keeps its connection with `auto`, and is left connected."""
    import ray

    if ray.is_initialized():
        cluster = _describe(ray, owned=False)
        if spec != AUTO:
            raise HoigenError(f"this process is already connected to the Ray cluster at {cluster.address}; pass "
                              "--ray auto to use it, or call ray.shutdown() first.")
    else:
        env = os.environ.get("RAY_ADDRESS", "").strip()
        if spec != AUTO:
            _check_reachable(spec, "--ray")
        elif env and env != AUTO:
            _check_reachable(env, "RAY_ADDRESS")
        try:
            ray.init(address=spec, log_to_driver=False, logging_level=logging.WARNING)
        except Exception as err:  # noqa: BLE001 - any failure to connect is the address's, said in one sentence
            with contextlib.suppress(Exception):
                ray.shutdown()
            _connect_error(err, spec, env, ray.__version__)
        cluster = _describe(ray, owned=True)
    try:
        if cluster.cpus < 1:
            raise HoigenError(f"the Ray cluster at {cluster.address} has no CPU to run a job on; add a node with "
                              "`ray start --address ADDRESS --num-cpus N`.")
        yield cluster
    finally:
        if cluster.owned:
            ray.shutdown()


def _node_job(job, out_dir: Path, options, driver_version: str):
    """The Ray task: run_job on this node with one torch thread, after checking that this node
    runs the driver's hoigen and sees the batch folder and the scene. Returns (row, host name)."""
    from hoigen.batch import _failed_row, _single_thread, run_job

    host = socket.gethostname()
    if __version__ != driver_version:
        return _failed_row(job, 0.0, f"Ray node {plain(host, 60)} runs hoigen {__version__}, the driver "
                                     f"{driver_version}; install the same hoigen on every node."), host
    for what, there in (("the batch folder", out_dir.is_dir()), ("the scene", job.scene.is_file())):
        if not there:
            path = out_dir if what == "the batch folder" else job.scene
            return _failed_row(job, 0.0, f"Ray node {plain(host, 60)} does not see {what} {plain(path)}; "
                                         f"{_SHARED_FS}."), host
    _single_thread()
    return run_job(job, out_dir, options), host


def _arrived(job, row, host: str, out_dir: Path):
    """`row` of `job`, or a failed row when the driver does not find the run folder the task
    reports (the node wrote into a folder of the same path on another file system)."""
    from hoigen.batch import _failed_row, _sha256_file
    from hoigen.conventions import MOTION_FILE

    if row.status == "failed":
        return row
    run_dir = out_dir / row.job
    motion = run_dir / MOTION_FILE
    if all((run_dir / o).is_file() for o in row.outputs) and motion.is_file() and \
            _sha256_file(motion) == row.motion_sha256:
        return row
    return _failed_row(job, row.seconds, f"Ray node {plain(host, 60)} wrote its run folder, but {plain(run_dir)} "
                                         f"on this machine does not hold it; {_SHARED_FS}.")


def execute(jobs: list, out_dir: Path, options, cluster: RayCluster, max_tasks: int | None) -> Iterator:
    """The rows of `jobs` as their tasks finish (ray.wait), at most `max_tasks` tasks at once
    (None: all submitted, the cluster's CPUs decide). out_dir must be absolute: a task's working
    folder is not the driver's. A task whose worker dies is a failed row; none is retried."""
    import ray

    from hoigen.batch import _failed_row

    task = ray.remote(num_cpus=1, max_retries=0)(_node_job)
    pending = list(jobs)
    running: dict = {}
    limit = len(jobs) if max_tasks is None else max_tasks
    try:
        while pending or running:
            while pending and len(running) < limit:
                job = pending.pop(0)
                running[task.remote(job, out_dir, options, __version__)] = job
            (ref,), _ = ray.wait(list(running), num_returns=1)
            job = running.pop(ref)
            try:
                row, host = ray.get(ref)
            except Exception as err:  # noqa: BLE001 - the worker or its node died (killed, out of memory)
                yield _failed_row(job, 0.0, f"the Ray worker running it stopped ({type(err).__name__}: "
                                            f"{plain(str(err).splitlines()[0] if str(err) else '', 200)}); run "
                                            "the batch again to retry it.")
                continue
            yield _arrived(job, row, host, out_dir)
    finally:
        for ref in running:  # interrupted: no task of this batch goes on writing
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
