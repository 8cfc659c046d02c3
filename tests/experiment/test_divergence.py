"""Why MAPPO's loss goes to NaN on wheel (docs/stack.md, "MAPPO diverges on wheel").

The policy is built the way BenchMARL's MAPPO builds it, from BenchMARL's own defaults
(``mappo.yaml``): a ``NormalParamExtractor`` with its scale mapping feeding a
``ProbabilisticActor`` over TorchRL's ``TanhNormal`` (or ``IndependentNormal``), and
TorchRL's ``ClipPPOLoss``. Only the actor's two outputs are set by hand: a mean past the
action bound and a scale at the mapping's floor, which is where the run-level reproducer
(``benchmarks/wheel_divergence.py``) finds the policy the iteration before it diverges.
"""

import math

import pytest
import torch
from benchmarl.algorithms import MappoConfig
from tensordict import TensorDict
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.modules import IndependentNormal, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import ClipPPOLoss

N_ACTIONS = 2  # wheel: a 2-D force per agent
LOC = 8.0  # past atanh(1 - 1e-6) = 7.25, where TanhNormal clamps
RAW_SCALE = -20.0  # softplus(-20 + bias) is ~0: the scale sits at the mapping's floor
# exp() of a float32 above this is inf
EXP_OVERFLOW = math.log(torch.finfo(torch.float32).max)


class Head(nn.Module):
    """An actor network reduced to its output: one mean and one raw scale per action."""

    def __init__(self, loc):
        super().__init__()
        self.loc = nn.Parameter(torch.full((N_ACTIONS,), loc))
        self.raw_scale = nn.Parameter(torch.full((N_ACTIONS,), RAW_SCALE))

    def forward(self, observation):
        batch = observation.shape[:-1]
        return torch.cat([self.loc.expand(*batch, -1), self.raw_scale.expand(*batch, -1)], -1)


def mappo_loss(scale_mapping, use_tanh_normal, loc=LOC):
    head = Head(loc)
    module = TensorDictModule(
        nn.Sequential(head, NormalParamExtractor(scale_mapping=scale_mapping)),
        in_keys=["observation"],
        out_keys=["loc", "scale"],
    )
    if use_tanh_normal:
        bounds = {"low": -torch.ones(N_ACTIONS), "high": torch.ones(N_ACTIONS)}
        distribution = {"distribution_class": TanhNormal, "distribution_kwargs": bounds}
    else:
        distribution = {"distribution_class": IndependentNormal}
    actor = ProbabilisticActor(
        module, in_keys=["loc", "scale"], out_keys=["action"], return_log_prob=True, **distribution
    )
    critic = ValueOperator(nn.Linear(3, 1), in_keys=["observation"])
    defaults = MappoConfig.get_from_yaml()
    loss = ClipPPOLoss(
        actor,
        critic,
        clip_epsilon=defaults.clip_epsilon,
        entropy_coeff=defaults.entropy_coef,
        normalize_advantage=False,
    )
    return head, actor, loss


def collect(actor, advantage):
    """One stored sample per advantage, as MAPPO's collector stores it (action and log-prob)."""
    batch = TensorDict({"observation": torch.zeros(len(advantage), 3)}, [len(advantage)])
    with torch.no_grad():
        actor(batch)
    batch.set("advantage", torch.tensor(advantage).unsqueeze(-1))
    batch.set("value_target", torch.zeros(len(advantage), 1))
    return batch


def update(head, loss, batch, shift):
    """The PPO objective and its gradient on the mean after the mean moved by ``-shift``."""
    with torch.no_grad():
        head.loc.sub_(shift)
    head.zero_grad()
    log_weight = loss._log_weight(batch.clone(), batch.shape)[0]
    objective = loss(batch.clone())["loss_objective"]
    objective.backward()
    return log_weight, objective.detach(), head.loc.grad


def test_benchmarl_mappo_defaults_are_the_ones_tested():
    defaults = MappoConfig.get_from_yaml()
    assert defaults.use_tanh_normal is True
    assert defaults.scale_mapping == "biased_softplus_1.0"
    assert defaults.entropy_coef == 0.0


def test_a_saturated_action_is_stored_at_the_clamp_and_scored_far_in_the_tail():
    _, actor, _ = mappo_loss("biased_softplus_1.0", use_tanh_normal=True)
    batch = collect(actor, [1.0])
    assert batch["scale"].min().item() == pytest.approx(0.01, rel=1e-3)
    # tanh(8) rounds to 1 in float32; SafeTanhTransform stores 1 - 1e-6 instead, whose
    # pre-image is atanh(1 - 1e-6) = 7.25, 75 scales below the mean it was sampled from.
    eps = torch.finfo(torch.float32).resolution
    assert batch["action"].max().item() == pytest.approx(1 - eps, abs=1e-7)
    z = (math.atanh(1 - eps) - LOC) / 0.01
    assert z < -70
    assert batch["action_log_prob"].item() < -0.5 * z**2  # about -5,625 over two actions


def test_a_small_shift_of_the_mean_overflows_the_ratio_and_the_gradient():
    head, actor, loss = mappo_loss("biased_softplus_1.0", use_tanh_normal=True)
    # The mean moves by 0.05, 0.6% of itself: d log_prob / d loc = -z / scale = 7,500 per action,
    # so the log-ratio is 727.
    log_weight, objective, grad = update(head, loss, collect(actor, [-1.0]), 0.05)
    assert torch.isfinite(log_weight).all()
    assert log_weight.min().item() > EXP_OVERFLOW  # the ratio exp(log_weight) is inf
    assert objective.item() == math.inf  # negative advantage: min() picks the inf unclipped term
    assert torch.isinf(grad).all()
    # clip_grad_norm_ scales by max_norm / inf = 0, and 0 * inf is NaN: the NaN weights.
    nn.utils.clip_grad_norm_([head.loc], max_norm=1.0)
    assert torch.isnan(head.loc.grad).all()

    head, actor, loss = mappo_loss("biased_softplus_1.0", use_tanh_normal=True)
    _, objective, grad = update(head, loss, collect(actor, [1.0]), 0.05)
    # Positive advantage: min() picks the clipped term, so the loss is finite, but the backward
    # pass of exp() still multiplies a zero gradient by inf: NaN.
    assert math.isfinite(objective.item())
    assert torch.isnan(grad).all()


def test_a_plain_gaussian_scores_the_action_it_sampled():
    head, actor, loss = mappo_loss("biased_softplus_1.0", use_tanh_normal=False)
    batch = collect(actor, [-1.0, 1.0])
    # No clamp: the stored action is the sample, within a few scales of the mean.
    assert (batch["action"] - LOC).abs().max().item() < 0.1
    for shift in (0.05, 0.5, 5.0):
        log_weight, objective, grad = update(head, loss, batch, shift)
        assert log_weight.max().item() < EXP_OVERFLOW
        assert math.isfinite(objective.item())
        assert torch.isfinite(grad).all()


def test_a_higher_scale_floor_moves_the_overflow_but_keeps_it():
    # The log-ratio of a stored action is at most N * z**2 / 2 (z: its pre-image's distance from
    # the old mean, in old scales, plus a log of scales), so it can overflow once the mean lies
    # sqrt(2 * 88.7 / 2) = 9.4 scales past the clamp at 7.25: past 7.34 at the floor 0.01, past
    # 8.19 at 0.1. The floor 0.1 keeps a mean at 8 safe and one at 10 not.
    head, actor, loss = mappo_loss("biased_softplus_1.0_0.1", use_tanh_normal=True)
    batch = collect(actor, [-1.0])
    assert batch["scale"].min().item() == pytest.approx(0.1, rel=1e-3)
    for shift in (0.05, 0.75 - 0.05):  # the second puts the mean on the pre-image: the maximum
        log_weight, objective, grad = update(head, loss, batch, shift)
        assert log_weight.max().item() < EXP_OVERFLOW
        assert math.isfinite(objective.item()) and torch.isfinite(grad).all()

    head, actor, loss = mappo_loss("biased_softplus_1.0_0.1", use_tanh_normal=True, loc=10.0)
    log_weight, objective, grad = update(head, loss, collect(actor, [-1.0]), 1.0)
    assert log_weight.min().item() > EXP_OVERFLOW
    assert objective.item() == math.inf and torch.isinf(grad).all()
