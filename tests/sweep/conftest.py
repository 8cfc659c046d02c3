"""One local Ray instance for the Ray tests of this folder, checked for leftovers at the end;
helpers to find a test's processes and what they listen on (the ``procs`` fixture)."""

from __future__ import annotations

import ipaddress
import os
from pathlib import Path
from types import SimpleNamespace

import pytest

from collabmarl.sweep.local_cluster import wait_for
from collabmarl.sweep.status import proc_stat


def _stat(pid: int) -> tuple[int, str, int] | None:
    """(parent pid, state, start time) of a process, or None if it is gone."""
    fields = proc_stat(pid)
    return None if fields is None else (int(fields[1]), fields[0], int(fields[19]))


def descendants(root: int) -> dict[int, int]:
    """Live (non-zombie) descendants of ``root``: pid -> start time."""
    parents: dict[int, list[int]] = {}
    info = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (st := _stat(int(entry.name))) is not None:
            parents.setdefault(st[0], []).append(int(entry.name))
            info[int(entry.name)] = st
    found, stack = {}, [root]
    while stack:
        for child in parents.get(stack.pop(), []):
            if info[child][1] != "Z":
                found[child] = info[child][2]
                stack.append(child)
    return found


def mentioning(text: str) -> dict[int, int]:
    """Live processes whose command line contains ``text``: pid -> start time."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        st = _stat(int(entry.name))
        if text in cmdline and st is not None and st[1] != "Z":
            found[int(entry.name)] = st[2]
    return found


def alive(processes: dict[int, int]) -> dict[int, int]:
    """Those of ``processes`` still running (same pid and start time, not a zombie)."""
    return {
        pid: start
        for pid, start in processes.items()
        if (st := _stat(pid)) is not None and st[2] == start and st[1] != "Z"
    }


def wait_gone(processes: dict[int, int], timeout: float = 15) -> None:
    """Wait until none of ``processes`` runs; fail naming those left behind."""
    try:
        wait_for(lambda: not alive(processes), timeout, "the processes to exit")
    except TimeoutError:
        raise AssertionError(f"processes left behind: {sorted(alive(processes))}") from None


def listening(pids) -> dict[int, list[str]]:
    """TCP sockets in LISTEN state of ``pids``: pid -> ``["ADDRESS:PORT", ...]``."""
    owner = {}
    for pid in pids:
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:["):
                owner[link[8:-1]] = pid
    found: dict[int, list[str]] = {}
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] != "0A" or fields[9] not in owner:  # 0A: LISTEN
                continue
            ip_hex, port_hex = fields[1].split(":")
            raw = bytes.fromhex(ip_hex)  # 32-bit words in host (little-endian) order
            raw = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
            address = f"{ipaddress.ip_address(raw)}:{int(port_hex, 16)}"
            found.setdefault(owner[fields[9]], []).append(address)
    return found


def is_loopback(address: str) -> bool:
    """Whether ``ADDRESS:PORT`` is on 127.0.0.0/8 or ::1 (IPv4-mapped included)."""
    ip = ipaddress.ip_address(address.rsplit(":", 1)[0])
    mapped = getattr(ip, "ipv4_mapped", None)
    return ip.is_loopback or (mapped is not None and mapped.is_loopback)


@pytest.fixture(scope="session")
def procs() -> SimpleNamespace:
    """The process helpers of this file (test modules cannot import conftest)."""
    return SimpleNamespace(
        descendants=descendants, mentioning=mentioning, alive=alive, wait_gone=wait_gone,
        listening=listening, is_loopback=is_loopback,
    )  # fmt: skip


@pytest.fixture(scope="module")
def ray_session(tmp_path_factory):
    """A 2-CPU local Ray instance with $HOME pointed at an empty folder.

    At the end: Ray's processes (children of this process, and anything naming the session's
    temp folder) must be gone, the temp folder removed, and nothing written under $HOME.
    """
    from collabmarl.sweep.ray_executor import RaySession

    home = tmp_path_factory.mktemp("home")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOME", str(home))
        for key in ("RAY_ADDRESS", "RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH", "RAY_AUTH_MODE"):
            mp.delenv(key, raising=False)
        before = descendants(os.getpid())
        session = RaySession(num_cpus=2).start()
        temp_dir = session.temp_dir
        assert temp_dir is not None and len(str(temp_dir)) < 40
        try:
            yield session
        finally:
            ours = {**descendants(os.getpid()), **mentioning(str(temp_dir))}
            ours = {p: s for p, s in ours.items() if p not in before}
            session.shutdown()
    assert ours, "found no Ray process to check: the check itself is broken"
    wait_gone(ours)
    assert not temp_dir.exists()
    assert not (home / ".ray").exists(), "Ray wrote under $HOME"
    assert "RAY_AUTH_TOKEN" not in os.environ
