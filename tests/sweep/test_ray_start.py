"""A SIGTERM that comes while the driver starts Ray: ``ray.init`` has put in a SIGTERM handler of
its own, which exits with status 15 and says nothing. The driver must stop as after any
SIGTERM (the CLI's exit 143 and its note), with Ray's processes gone and the signal's default
back. A module of its own: it starts its own Ray instance, which the module-wide one of
``test_ray.py`` would stand in for."""

from __future__ import annotations

import os
import signal

import pytest

pytestmark = pytest.mark.timeout(240)


def test_a_sigterm_while_ray_starts_stops_the_driver_as_a_sigterm_does(
    tmp_path, monkeypatch, procs, request
):
    import ray

    from collabmarl.sweep.ray_executor import RayExecutor, RaySession

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    for key in ("RAY_ADDRESS", "RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH", "RAY_AUTH_MODE"):
        monkeypatch.delenv(key, raising=False)
    assert not ray.is_initialized()
    real_init = ray.init
    handlers, started = [], {}
    before = procs.descendants(os.getpid())

    def init_then_sigterm(*args, **kwargs):
        real_init(*args, **kwargs)
        handlers.append(signal.getsignal(signal.SIGTERM))
        started.update({p: t for p, t in procs.descendants(os.getpid()).items() if p not in before})
        os.kill(os.getpid(), signal.SIGTERM)  # lands in Ray's handler, as soon as this returns

    monkeypatch.setattr(ray, "init", init_then_sigterm)
    # As in a fresh driver (an earlier ray.init in this process leaves Ray's handler behind).
    default = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    request.addfinalizer(lambda: signal.signal(signal.SIGTERM, default))
    executor = RayExecutor(RaySession(num_cpus=1))
    with pytest.raises(KeyboardInterrupt), executor:
        pytest.fail("the executor started in spite of the SIGTERM")
    # The SIGTERM met Ray's own handler (else this test no longer tests anything).
    assert handlers and handlers[0] not in (signal.SIG_DFL, executor._on_sigterm)
    assert executor.terminated
    assert not ray.is_initialized()
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    assert started, "Ray started no process: the check of what is left is broken"
    procs.wait_gone(started)
