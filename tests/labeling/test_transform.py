import pytest
import torch
from benchmarl.environments import VmasTask
from tensordict import TensorDict
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from collabmarl.errors import CollabError
from collabmarl.labeling import CoalitionLabel

LABELS = [0, 0, 1, 1]


def hand_made(batch=3, n=4, d=16, seed=0):
    obs = torch.randn(batch, n, d, generator=torch.Generator().manual_seed(seed))
    return obs, TensorDict({("agents", "observation"): obs.clone()}, batch_size=[batch])


@pytest.fixture(scope="module")
def balance_env():
    task = VmasTask.BALANCE.get_from_yaml()
    return task.get_env_fun(num_envs=2, continuous_actions=True, seed=0, device="cpu")()


def test_scalar_label_appends_one_column_equal_to_the_labels():
    obs, td = hand_made()
    out = CoalitionLabel(LABELS, group="agents")._call(td)["agents", "observation"]
    assert out.shape == (3, 4, 17)
    assert torch.equal(out[..., :16], obs)
    assert torch.equal(out[..., 16], torch.tensor(LABELS, dtype=torch.float32).expand(3, 4))


def test_onehot_label_appends_one_column_per_coalition():
    obs, td = hand_made()
    out = CoalitionLabel(LABELS, group="agents", encoding="onehot")._call(td)[
        "agents", "observation"
    ]
    assert out.shape == (3, 4, 18)
    expected = torch.tensor([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    for b in range(3):
        assert torch.equal(out[b, :, 16:], expected)


def test_aggregate_appends_the_coalition_mean():
    labels = [0, 1, 0, 2]
    obs, td = hand_made()
    t = CoalitionLabel(labels, group="agents", label=False, aggregate=True)
    out = t._call(td)["agents", "observation"]
    assert out.shape == (3, 4, 32)
    for i, c in enumerate(labels):
        mates = [j for j, cj in enumerate(labels) if cj == c]
        torch.testing.assert_close(out[:, i, 16:], obs[:, mates].mean(dim=1))


def test_label_and_aggregate_order():
    obs, td = hand_made()
    out = CoalitionLabel(LABELS, group="agents", aggregate=True)._call(td)["agents", "observation"]
    assert out.shape == (3, 4, 16 + 1 + 16)
    assert torch.equal(out[..., 16], torch.tensor(LABELS, dtype=torch.float32).expand(3, 4))
    torch.testing.assert_close(out[:, 0, 17:], obs[:, :2].mean(dim=1))


def test_labels_are_buffers_and_can_change():
    t = CoalitionLabel(LABELS, group="agents", encoding="onehot")
    assert {"labels", "rows", "means"} <= dict(t.named_buffers()).keys()
    t.set_labels([1, 1, 0, 0])
    _, td = hand_made()
    out = t._call(td)["agents", "observation"]
    assert torch.equal(out[0, :, 16], torch.tensor([0.0, 0.0, 1.0, 1.0]))
    with pytest.raises(CollabError, match=r"must lie in 0..1"):
        t.set_labels([0, 1, 2, 0])
    with pytest.raises(CollabError, match=r"has 3 entries but group 'agents' has 4 agents"):
        t.set_labels([0, 1, 0])


def test_transform_that_does_nothing_is_refused():
    with pytest.raises(CollabError, match=r"label=False and aggregate=False"):
        CoalitionLabel(LABELS, group="agents", label=False)


@pytest.mark.parametrize(
    ("kwargs", "width"),
    [
        ({"encoding": "scalar"}, 17),
        ({"encoding": "onehot"}, 18),
        ({"aggregate": True}, 33),
        ({"encoding": "onehot", "aggregate": True}, 34),
        ({"label": False, "aggregate": True}, 32),
    ],
)
def test_env_specs_are_widened(balance_env, kwargs, width):
    env = TransformedEnv(balance_env, CoalitionLabel(LABELS, group="agents", **kwargs))
    check_env_specs(env)
    assert env.observation_spec["agents", "observation"].shape == (2, 4, width)
    assert env.reset()["agents", "observation"].shape == (2, 4, width)
    rollout = env.rollout(3)
    assert rollout["next", "agents", "observation"].shape == (2, 3, 4, width)


def test_wrong_number_of_agents_in_env(balance_env):
    with pytest.raises(CollabError, match=r"observes 4 agents but the coalition labels cover 3"):
        _ = TransformedEnv(balance_env, CoalitionLabel([0, 0, 1], group="agents")).observation_spec
