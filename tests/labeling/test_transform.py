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


def test_image_observations_get_label_planes():
    """[batch, n, H, W, C] with feature_dims=3: k constant planes, and means over agents."""
    obs = torch.randn(2, 4, 3, 5, 2, generator=torch.Generator().manual_seed(1))
    td = TensorDict({("agents", "observation"): obs.clone()}, batch_size=[2])
    t = CoalitionLabel(LABELS, group="agents", encoding="onehot", aggregate=True, feature_dims=3)
    out = t._call(td)["agents", "observation"]
    assert out.shape == (2, 4, 3, 5, 2 + 2 + 2)
    assert torch.equal(out[..., :2], obs)
    for i, c in enumerate(LABELS):
        assert torch.equal(out[:, i, ..., 2:4], torch.eye(2)[c].expand(2, 3, 5, 2))
        mates = [j for j, cj in enumerate(LABELS) if cj == c]
        torch.testing.assert_close(out[:, i, ..., 4:], obs[:, mates].mean(dim=1))
    t.set_labels([1, 1, 0, 0])
    torch.testing.assert_close(t.relabel(out)[:, 0, ..., 2:4], torch.eye(2)[1].expand(2, 3, 5, 2))


def test_state_gets_every_agents_label_but_no_means():
    obs, td = hand_made()
    td["state"] = torch.zeros(3, 7)
    t = CoalitionLabel([0, 1, 1, 0], group="agents", aggregate=True, state_key="state")
    out = t._call(td)
    assert out["agents", "observation"].shape == (3, 4, 16 + 1 + 16)
    assert torch.equal(
        out["state"], torch.cat([torch.zeros(3, 7), torch.tensor([0.0, 1, 1, 0]).expand(3, 4)], -1)
    )
    t.set_labels([1, 1, 1, 0])
    unbatched = TensorDict({("agents", "observation"): obs[0], "state": torch.zeros(7)})
    assert torch.equal(t._call(unbatched)["state"][7:], torch.tensor([1.0, 1, 1, 0]))


def test_an_image_state_gets_label_planes():
    td = TensorDict({("agents", "observation"): torch.zeros(2, 3), "state": torch.zeros(4, 4, 5)})
    t = CoalitionLabel([0, 1], group="agents", encoding="onehot", state_key="state")
    state = t._call(td)["state"]
    assert state.shape == (4, 4, 5 + 2 * 2)
    assert torch.equal(state[..., 5:], torch.tensor([1.0, 0, 0, 1]).expand(4, 4, 4))


def test_aggregate_only_leaves_the_state_alone():
    t = CoalitionLabel(LABELS, group="agents", label=False, aggregate=True, state_key="state")
    assert t.state_key is None


def test_state_spec_is_widened_and_must_exist(balance_env):
    from torchrl.data import Composite, Unbounded

    spec = Composite(
        {("agents", "observation"): Unbounded(shape=(4, 16)), "state": Unbounded(shape=(9,))}
    )
    spec = CoalitionLabel(
        LABELS, group="agents", encoding="onehot", state_key="state"
    ).transform_observation_spec(spec)
    assert spec["agents", "observation"].shape == (4, 18) and spec["state"].shape == (9 + 8,)
    with pytest.raises(
        CollabError,
        match=r"the env has no global state 'state' for the coalition labels of group 'agents'",
    ):
        _ = TransformedEnv(
            balance_env, CoalitionLabel(LABELS, group="agents", state_key="state")
        ).observation_spec


@pytest.mark.parametrize("value", [0, -1, 1.0, True])
def test_feature_dims_must_be_a_positive_integer(value):
    with pytest.raises(
        CollabError, match=rf"feature_dims={value!r} must be an integer of at least 1"
    ):
        CoalitionLabel(LABELS, group="agents", feature_dims=value)
