"""Knowledge transfer by behaviour cloning (paper Section II.C, Equation 4).

The learner's policy is a Gaussian N(μ_φ(s), Σ) with a fixed diagonal covariance. Its mean
network μ_φ has the architecture of sb3's TRPO actor (a tanh MLP and a linear head), so that the
cloned weights can be copied into TRPO unchanged (:func:`mbtrpo.core.learner.warm_start`). μ_φ is
trained by minibatch SGD on ½‖a − μ_φ(s)‖² over the planner's transitions D_RL, on states
normalised with the statistics that the learner's observation normaliser then starts from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor, nn

from mbtrpo.config.sections import TransferConfig
from mbtrpo.core.minibatches import minibatch_epochs

# Matches sb3's VecNormalize: (obs - mean) / sqrt(var + epsilon), clipped to ±clip_obs.
NORMALISER_EPSILON = 1e-8
NORMALISER_CLIP = 10.0


@dataclass(frozen=True)
class ObservationStatistics:
    """Mean and variance of observations, shape [S] each; how the learner sees states."""

    mean: Tensor
    var: Tensor
    count: int
    """Observations behind the statistics; 0 for :meth:`identity` (no normalisation)."""

    @staticmethod
    def of(states: Tensor) -> ObservationStatistics:
        return ObservationStatistics(
            states.mean(dim=0), states.var(dim=0, correction=0), int(states.shape[0])
        )

    @staticmethod
    def identity(state_dim: int) -> ObservationStatistics:
        return ObservationStatistics(torch.zeros(state_dim), torch.ones(state_dim), 0)

    def normalise(self, states: Tensor) -> Tensor:
        if self.count == 0:
            return states
        scaled = (states - self.mean) / torch.sqrt(self.var + NORMALISER_EPSILON)
        return scaled.clamp(-NORMALISER_CLIP, NORMALISER_CLIP)


class GaussianPolicy(nn.Module):
    """μ_φ(s): tanh MLP + linear head (sb3's actor layout), with a fixed log std.

    Args:
        state_dim: S. action_dim: A. hidden_sizes: tanh layer widths. log_std: fixed log σ.
    """

    def __init__(
        self, state_dim: int, action_dim: int, hidden_sizes: tuple[int, ...], log_std: float
    ) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = state_dim
        for hidden in hidden_sizes:
            layers += [nn.Linear(width, hidden), nn.Tanh()]
            width = hidden
        self.latent = nn.Sequential(*layers)
        self.mean_head = nn.Linear(width, action_dim)
        self.log_std: Tensor
        self.register_buffer("log_std", torch.full((action_dim,), float(log_std)))

    def forward(self, normalised_states: Tensor) -> Tensor:
        """Mean action μ_φ(s) for normalised states [B, S] -> [B, A]."""
        mean: Tensor = self.mean_head(self.latent(normalised_states))
        return mean


@dataclass(frozen=True)
class CloningEpoch:
    """Losses of one BC epoch: mean ½‖a − μ(s)‖² per transition."""

    epoch: int
    train_loss: float
    validation_loss: float


@dataclass
class ClonedPolicy:
    """The outcome of behaviour cloning."""

    policy: GaussianPolicy
    statistics: ObservationStatistics
    history: list[CloningEpoch]
    samples: int
    """Transitions cloned (training and validation together)."""
    explained_variance: float = math.nan
    """Share of the labels' variance the clone's mean explains on the held-out pairs,
    1 − Σ_d Var(a_d − μ_d) / Σ_d Var(a_d) (NaN without held-out pairs): 1 is a perfect fit,
    0 is no better than the labels' mean action."""
    explained_variance_per_dim: list[float] = field(default_factory=list)
    """The same per action dimension, 1 − Var(a_d − μ_d) / Var(a_d), length A."""


def explained_variance(predictions: Tensor, targets: Tensor) -> tuple[float, list[float]]:
    """``(overall, per dimension)`` explained variance of ``targets[N, A]`` by
    ``predictions[N, A]`` (NaN where N < 2 or a dimension's targets do not vary)."""
    if targets.shape[0] < 2:
        return math.nan, [math.nan] * int(targets.shape[1])
    residual = (targets - predictions).var(dim=0, correction=0).double()
    total = targets.var(dim=0, correction=0).double()
    per_dim = [
        float(1.0 - r / t) if float(t) > 0 else math.nan
        for r, t in zip(residual, total, strict=True)
    ]
    overall = float(1.0 - residual.sum() / total.sum()) if float(total.sum()) > 0 else math.nan
    return overall, per_dim


def half_squared_error(policy: GaussianPolicy, states: Tensor, actions: Tensor) -> float:
    """Mean over transitions of ½‖a − μ(s)‖² (states already normalised)."""
    with torch.inference_mode():
        return float(0.5 * ((policy(states) - actions) ** 2).sum(dim=-1).mean())


def clone_behaviour(
    states: Tensor,
    actions: Tensor,
    hidden_sizes: tuple[int, ...],
    config: TransferConfig,
    generator: torch.Generator,
    normalise_states: bool = True,
    epochs: int | None = None,
) -> ClonedPolicy:
    """Fit μ_φ to the planner's (state, action) pairs: ``states[N, S]``, ``actions[N, A]``.

    States are normalised with their own statistics (or not at all, when the learner does not
    normalise observations). A random ``config.validation_fraction`` of the pairs is held out to
    report the validation loss per epoch and the fit's explained variance. The initial weights
    come from ``generator``. ``epochs`` overrides ``config.epochs`` (DAgger's refits).
    """
    count = int(states.shape[0])
    if count == 0:
        raise ValueError("behaviour cloning needs at least one planner transition")
    statistics = (
        ObservationStatistics.of(states)
        if normalise_states
        else ObservationStatistics.identity(int(states.shape[1]))
    )
    inputs = statistics.normalise(states)
    order = torch.randperm(count, generator=generator)
    held_out = round(config.validation_fraction * count) if count > 1 else 0
    validation, train = order[:held_out], order[held_out:]

    policy = GaussianPolicy(states.shape[1], actions.shape[1], hidden_sizes, config.log_std)
    with torch.no_grad():
        for parameter in policy.parameters():
            # A seeded init, independent of the global RNG: same seed, same clone.
            bound = 1.0 / max(1, parameter.shape[-1]) ** 0.5
            parameter.copy_((torch.rand(parameter.shape, generator=generator) * 2 - 1) * bound)
    optimizer = torch.optim.Adam(
        policy.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )

    def loss_of(batch: Tensor) -> Tensor:
        chosen = train[batch]
        loss: Tensor = 0.5 * ((policy(inputs[chosen]) - actions[chosen]) ** 2).sum(dim=-1).mean()
        return loss

    history: list[CloningEpoch] = []
    losses = minibatch_epochs(
        len(train),
        config.batch_size,
        config.epochs if epochs is None else epochs,
        generator,
        optimizer,
        loss_of,
    )
    for epoch, train_loss in enumerate(losses, start=1):
        validation_loss = (
            half_squared_error(policy, inputs[validation], actions[validation])
            if held_out
            else float("nan")
        )
        history.append(CloningEpoch(epoch, train_loss, validation_loss))
    with torch.inference_mode():
        overall, per_dim = explained_variance(policy(inputs[validation]), actions[validation])
    return ClonedPolicy(policy, statistics, history, count, overall, per_dim)
