"""The free-space check before a sweep: checkpoint sizes measured in the sweep folder."""

from __future__ import annotations

from collabmarl.sweep.grid import GridSpec, expand
from collabmarl.sweep.space import _measured, _spaces
from collabmarl.sweep.status import RunFiles


def test_a_checkpoint_in_the_sweep_folder_is_measured_for_its_task_and_algorithm(tmp_path):
    grid = GridSpec(tasks=["vmas/balance"], algorithms=["mappo"], variants=["none", "c"],
                    seeds=[0, 1], experiment="smoke", checkpoint_interval=200)  # fmt: skip
    runs = expand(grid)  # none s0, c s0, none s1, c s1
    bench = RunFiles.of(tmp_path, runs[0].run_id).folder / "mappo_balance_mlp__1a2b"
    (bench / "checkpoints").mkdir(parents=True)
    (bench / "config.pkl").write_bytes(b"")
    (bench / "checkpoints" / "checkpoint_200.pt").write_bytes(b"\0" * 1000)
    (bench / "checkpoints" / "checkpoint_400.pt").write_bytes(b"\0" * 3000)
    assert _measured(tmp_path, runs) == {("vmas/balance", "mappo"): 3000}
    spaces = _spaces(tmp_path, grid, runs[1:])
    assert spaces[runs[2].run_id].measured and spaces[runs[2].run_id].checkpoint == 3000
    assert not spaces[runs[1].run_id].measured  # c-mappo: estimated from its config
    assert spaces[runs[1].run_id].checkpoint > 3000
