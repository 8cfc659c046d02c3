"""BenchMARL's loggers on COLLAB runs (the ``loggers`` extra): csv, TensorBoard, MLflow (a file
store under the run folder) and wandb (offline), each read back from what it wrote."""

import json
import struct
from pathlib import Path

import numpy as np
import pytest
import torch

from collabmarl.experiment.build import train
from collabmarl.experiment.collab import _log_hparams, _MLFlowLogger, _PyAVVideo
from collabmarl.labeling import CoalitionConfig

for _extra in ("tensorboard", "mlflow", "wandb"):  # the loggers extra (make install has it)
    pytest.importorskip(_extra)
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402
from tensorboard.plugins.hparams import plugin_data_pb2  # noqa: E402
from torchrl.record.loggers.tensorboard import TensorboardLogger  # noqa: E402

COALITION = {
    "coalition_variant": "c",
    "coalition_layout": "contiguous:2",
    "coalition_encoding": "scalar",
    "coalition_label": True,
    "coalition_aggregate": False,
    "coalition_labels_agents": "[0, 0, 1, 1]",
}


@pytest.fixture(autouse=True, scope="module")
def offline(tmp_path_factory):
    """Nothing leaves the machine: wandb offline (and pointed at a closed port, should it try
    anyway), MLflow's telemetry off, and both keep their settings and caches in tmp."""
    home = tmp_path_factory.mktemp("home")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("WANDB_MODE", "offline")
        mp.setenv("WANDB_BASE_URL", "http://127.0.0.1:9")
        mp.setenv("WANDB_SILENT", "true")
        for name in ("WANDB_CONFIG_DIR", "WANDB_CACHE_DIR", "WANDB_DATA_DIR"):
            mp.setenv(name, str(home / name.lower()))
        mp.setenv("MLFLOW_DISABLE_TELEMETRY", "true")
        mp.setenv("DO_NOT_TRACK", "true")
        mp.delenv("MLFLOW_ALLOW_FILE_STORE", raising=False)  # set by the run, undone after
        yield


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One smoke run with every logger at once and the evaluation video on (12-step episodes:
    an evaluation video of 11 frames)."""
    folder = tmp_path_factory.mktemp("loggers")
    experiment = train(
        [
            "algorithm=mappo",
            "task=vmas/balance",
            "experiment=smoke",
            "task.max_steps=12",
            "coalition.layout=contiguous:2",
            "experiment.render=true",
            "experiment.loggers=[csv,tensorboard,mlflow,wandb]",
            "+experiment.wandb_extra_kwargs.mode=offline",
            f"experiment.save_folder={folder}",
        ]
    )
    assert experiment.config.loggers == ["csv", "tensorboard", "mlflow", "wandb"]
    return Path(experiment.folder_name)


def _event_files(run: Path) -> list[EventAccumulator]:
    found = []
    for path in sorted(run.rglob("events.out.tfevents.*")):
        events = EventAccumulator(str(path), size_guidance={"images": 0, "scalars": 0})
        events.Reload()
        found.append(events)
    return found


def _tensorboard_hparams(events: EventAccumulator) -> dict:
    try:
        content = events.PluginTagToContent("hparams")
    except KeyError:
        return {}
    data = plugin_data_pb2.HParamsPluginData.FromString(content["_hparams_/session_start_info"])
    values = data.session_start_info.hparams  # protobuf Values: number, string or bool
    return {key: getattr(value, value.WhichOneof("kind")) for key, value in values.items()}


def test_tensorboard_has_the_scalars_the_coalition_hparams_and_the_video(run):
    files = _event_files(run)
    (main,) = [e for e in files if e.Tags()["scalars"]]
    scalars = main.Tags()["scalars"]
    assert "collection_reward_reward_mean" in scalars
    assert "eval_reward_episode_reward_mean" in scalars
    assert np.isfinite(main.Scalars("collection_reward_reward_mean")[0].value)
    (hparams,) = [h for h in map(_tensorboard_hparams, files) if h]
    assert {k: hparams[k] for k in COALITION} == {
        k: float(v) if isinstance(v, bool) else v for k, v in COALITION.items()
    }
    # each value whole (BenchMARL's own flattening splits strings: algorithm_name_0=c, ...)
    assert hparams["algorithm_name"] == "c-mappo"
    assert not [k for k in hparams if k.startswith("algorithm_name_")]
    assert "mlflow" in hparams["experiment_config"]  # the loggers asked for, all four
    (image,) = main.Images("eval_video")
    assert image.encoded_image_string.startswith(b"GIF8")
    assert (image.width, image.height) == (700, 700)


def test_mlflow_run_has_the_coalition_params_the_metrics_and_the_video(run):
    import mlflow

    client = mlflow.MlflowClient(tracking_uri=(run / "mlruns").as_uri())
    (experiment,) = [e for e in client.search_experiments() if e.name == run.name]
    (logged,) = client.search_runs([experiment.experiment_id])
    assert logged.info.status == "FINISHED"
    params = logged.data.params
    assert {k: params[k] for k in COALITION} == {k: str(v) for k, v in COALITION.items()}
    assert params["algorithm_name"] == "c-mappo"
    metrics = logged.data.metrics
    assert np.isfinite(metrics["collection_reward_reward_mean"])
    assert "eval_reward_episode_reward_mean" in metrics
    videos = client.list_artifacts(logged.info.run_id, "videos")
    assert [v.path for v in videos] == ["videos/eval_video_0.mp4"]
    # the store holds experiments only: no run folder or logger folder read as a broken one
    assert {p.name for p in (run / "mlruns").iterdir()} == {
        ".trash",
        "0",
        experiment.experiment_id,
    }


def _wandb_records(path: Path):
    """The records of a wandb ``.wandb`` file: a 7-byte header, then LevelDB's log format
    (32 KiB blocks of chunks, each a 7-byte header of crc, length and type) of protobufs."""
    from wandb.proto import wandb_internal_pb2

    data = path.read_bytes()
    assert data[:4] == b":W&B"
    pos, block, chunks = 7, 32 * 1024, b""
    while pos + 7 <= len(data):
        if block - pos % block < 7:  # a block's last bytes too few for a header: padding
            pos += block - pos % block
            continue
        _, length, kind = struct.unpack("<IHB", data[pos : pos + 7])
        if (length, kind) == (0, 0):
            break
        chunks += data[pos + 7 : pos + 7 + length]
        pos += 7 + length
        if kind in (1, 4):  # FULL or LAST
            yield wandb_internal_pb2.Record.FromString(chunks)
            chunks = b""


def test_wandb_offline_run_has_the_coalition_config_and_the_video(run):
    (offline,) = (run / "wandb").glob("offline-run-*")
    config = {}
    for record in _wandb_records(next(offline.glob("*.wandb"))):
        if record.WhichOneof("record_type") == "config":
            config.update({i.key: json.loads(i.value_json) for i in record.config.update})
    assert {k: config[k] for k in COALITION} == COALITION
    assert config["algorithm_name"] == "c-mappo"
    assert list((offline / "files" / "media" / "videos").rglob("*.mp4"))


def test_csv_logger_keeps_its_scalars_and_mp4(run):
    assert (run / run.name / "scalars" / "collection_reward_reward_mean.csv").is_file()
    assert (run / run.name / "videos" / "eval_video_0.mp4").is_file()


# Without training


def test_tensorboard_gets_each_hparam_whole_and_videos_as_gifs(tmp_path):
    logger = TensorboardLogger(exp_name="x", log_dir=str(tmp_path))
    _log_hparams([logger], {"coalition_layout": "[0, 1]"}, algorithm_name="c-mappo", seed=3,
                 task_config={"n_agents": 2})  # fmt: skip
    write = _PyAVVideo(logger)
    write("eval_video", torch.full((1, 5, 3, 8, 6), 200, dtype=torch.uint8), step=7)
    logger.experiment.flush()
    files = _event_files(tmp_path)
    (hparams,) = [h for h in map(_tensorboard_hparams, files) if h]
    assert hparams == {
        "coalition_layout": "[0, 1]",
        "algorithm_name": "c-mappo",
        "seed": 3.0,
        "task_config": "{'n_agents': 2}",
    }
    (image,) = next(e for e in files if e.Tags()["images"]).Images("eval_video")
    assert (image.step, image.width, image.height) == (7, 6, 8)
    assert image.encoded_image_string.startswith(b"GIF8")
    assert (tmp_path / "x" / "videos" / "eval_video_7.mp4").is_file()


def test_an_ended_mlflow_run_lets_the_next_run_of_the_process_start(tmp_path, monkeypatch):
    import mlflow

    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")
    uri = (tmp_path / "mlruns").as_uri()
    first = _MLFlowLogger(exp_name="a", tracking_uri=uri)
    first.end()
    second = _MLFlowLogger(exp_name="b", tracking_uri=uri)  # MLflow: "Run ... is already active"
    second.end()
    assert mlflow.active_run() is None
    client = mlflow.MlflowClient(tracking_uri=uri)
    for logger in (first, second):
        run = client.get_run(logger.experiment.info.run_id)
        assert run.info.status == "FINISHED"
        assert run.info.artifact_uri.startswith(Path(tmp_path / "mlruns").as_uri())
        assert run.info.run_id in run.info.artifact_uri  # inside the run's folder


def test_coalition_hparams_of_a_dynamic_layout_hold_its_settings():
    hparams = CoalitionConfig(layout="se", dynamic={"interval": 3}).hparams({"agents": 4})
    assert hparams["coalition_variant"] == "se"
    assert hparams["coalition_dynamic_interval"] == 3
    assert hparams["coalition_dynamic_steps"] == "null"
    assert hparams["coalition_labels_agents"] == "[0, 0, 0, 0]"  # dynamic.start: single
    assert all(isinstance(v, bool | int | float | str) for v in hparams.values())
    assert CoalitionConfig(layout="none").hparams({"agents": 4})["coalition_variant"] == "none"
