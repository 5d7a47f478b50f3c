"""The learned dynamics model f_θ(s, a) = s' − s (paper Equation 1; Nagabandi et al. 2017).

An MLP maps the z-normalised input (s, a) to the z-normalised state change. The normalisation
statistics are buffers of the module, recomputed from the training data at every :func:`fit`
(Nagabandi et al. do the same on the aggregated data), so that a saved model carries them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor, nn

from mbtrpo.config.sections import DynamicsConfig
from mbtrpo.core.data import Transitions
from mbtrpo.core.minibatches import minibatch_epochs

# Columns whose std is below this are treated as constant: dividing by ~0 would blow them up.
MIN_STD = 1e-6


def _mean_and_std(values: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Column mean, std and constancy of ``values[N, D]``; constant columns get std 1.

    Returns ``(mean[D], std[D], constant[D] bool)``. A single row counts as constant.
    """
    mean = values.mean(dim=0)
    std = values.std(dim=0, correction=0)
    constant = std < MIN_STD
    return mean, torch.where(constant, torch.ones_like(std), std), constant


class DeltaDynamicsModel(nn.Module):
    """MLP predicting the state change, with the data's normalisation built in.

    Args:
        state_dim: S, the size of a state.
        action_dim: A, the size of an action.
        hidden_sizes: widths of the hidden ReLU layers (paper: two of 500).
    """

    def __init__(self, state_dim: int, action_dim: int, hidden_sizes: tuple[int, ...]) -> None:
        super().__init__()
        self.state_dim = state_dim
        self.action_dim = action_dim
        self.hidden_sizes = tuple(hidden_sizes)
        layers: list[nn.Module] = []
        width = state_dim + action_dim
        for hidden in hidden_sizes:
            layers += [nn.Linear(width, hidden), nn.ReLU()]
            width = hidden
        layers.append(nn.Linear(width, state_dim))
        self.network = nn.Sequential(*layers)
        self.input_mean: Tensor
        self.input_std: Tensor
        self.delta_mean: Tensor
        self.delta_std: Tensor
        self.delta_scale: Tensor
        self.register_buffer("input_mean", torch.zeros(state_dim + action_dim))
        self.register_buffer("input_std", torch.ones(state_dim + action_dim))
        self.register_buffer("delta_mean", torch.zeros(state_dim))
        self.register_buffer("delta_std", torch.ones(state_dim))
        # delta_std with constant columns set to 0: those columns are predicted exactly as
        # their constant value, whatever the network outputs.
        self.register_buffer("delta_scale", torch.ones(state_dim))

    def set_normalisation(self, data: Transitions) -> None:
        """Set input and target statistics from ``data`` (kept on the model's device)."""
        device = self.input_mean.device
        self.input_mean, self.input_std, _ = _mean_and_std(data.inputs().to(device))
        self.delta_mean, self.delta_std, constant = _mean_and_std(data.deltas().to(device))
        self.delta_scale = torch.where(constant, torch.zeros_like(self.delta_std), self.delta_std)

    def forward(self, normalised_input: Tensor) -> Tensor:
        """Normalised (s, a) of shape [B, S + A] -> normalised state change [B, S]."""
        out: Tensor = self.network(normalised_input)
        return out

    def predict_next(self, state: Tensor, action: Tensor) -> Tensor:
        """Predicted next state s + f(s, a) for ``state[B, S]``, ``action[B, A]`` -> [B, S]."""
        normalised = (torch.cat((state, action), dim=-1) - self.input_mean) / self.input_std
        return state + self.forward(normalised) * self.delta_scale + self.delta_mean

    def save(self, path: str | Path) -> None:
        """Write weights, statistics and architecture to ``path`` (a torch file)."""
        torch.save(
            {
                "state_dim": self.state_dim,
                "action_dim": self.action_dim,
                "hidden_sizes": self.hidden_sizes,
                "state_dict": self.state_dict(),
            },
            path,
        )

    @classmethod
    def load(cls, path: str | Path) -> DeltaDynamicsModel:
        """Read a model written by :meth:`save`.

        Nothing is unpickled (``weights_only``: tensors, numbers, lists and dicts only), and the
        declared architecture must hold exactly the weights stored before a module is built (a
        crafted file cannot make its reader allocate more than the file holds). Raises
        ``ValueError`` for a file of another form, torch's own error for one that is not a
        weights-only torch file.
        """
        saved = torch.load(path, weights_only=True, map_location="cpu")
        if not isinstance(saved, dict) or not isinstance(saved.get("state_dict"), dict):
            raise ValueError(f"{Path(path).name} holds no state_dict")
        found = (saved.get("state_dim"), saved.get("action_dim"), *saved.get("hidden_sizes", ()))
        sizes = [size for size in found if isinstance(size, int) and size > 0]
        if len(sizes) != len(found):
            raise ValueError(f"{Path(path).name}: sizes {found} are not positive integers")
        state_dim, action_dim, *hidden = sizes
        widths = [state_dim + action_dim, *hidden, state_dim]
        declared = sum((i + 1) * o for i, o in itertools.pairwise(widths))
        stored = sum(
            t.numel() for k, t in saved["state_dict"].items() if str(k).startswith("network.")
        )
        if declared != stored:
            raise ValueError(f"{Path(path).name}: its weights do not fit its architecture")
        model = cls(state_dim, action_dim, tuple(hidden))
        model.load_state_dict(saved["state_dict"])
        return model


@dataclass(frozen=True)
class FitResult:
    """What one call of :func:`fit` did."""

    epochs: int
    final_loss: float
    """Mean training loss (MSE in normalised units, noise included) over the last epoch."""


def fit(
    model: DeltaDynamicsModel,
    data: Transitions,
    config: DynamicsConfig,
    epochs: int,
    generator: torch.Generator,
    optimizer: torch.optim.Optimizer | None = None,
    on_epoch: Callable[[int, float], None] | None = None,
) -> FitResult:
    """Train ``model`` on ``data`` for ``epochs`` passes of shuffled minibatches (Equation 2).

    Normalisation is recomputed from ``data`` first. Zero-mean Gaussian noise of std
    ``config.noise_std`` (in normalised units, i.e. a fraction of the data's std) is added to
    inputs and targets, as in the paper's preprocessing. Passing the same ``optimizer`` across
    calls keeps Adam's moments when fine-tuning. Training runs on the model's device; the
    shuffling and the noise are drawn from the CPU ``generator`` whatever the device, so that a
    seed draws the same numbers everywhere. ``on_epoch(epoch, loss)`` is called after each pass
    (1-based), for progress.
    """
    if len(data) == 0:
        raise ValueError("cannot fit the dynamics model on an empty data set")
    if epochs == 0:
        return FitResult(epochs=0, final_loss=float("nan"))
    model.set_normalisation(data)
    device = model.input_mean.device
    inputs = (data.inputs().to(device) - model.input_mean) / model.input_std
    targets = (data.deltas().to(device) - model.delta_mean) / model.delta_std
    if optimizer is None:
        optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
    noise_std = config.noise_std

    def loss_of(batch: Tensor) -> Tensor:
        on_device = batch.to(device)
        x, y = inputs[on_device], targets[on_device]
        if noise_std > 0:
            x = x + noise_std * torch.randn(x.shape, generator=generator).to(device)
            y = y + noise_std * torch.randn(y.shape, generator=generator).to(device)
        return nn.functional.mse_loss(model(x), y)

    model.train()
    last_epoch_loss = math.nan
    passes = minibatch_epochs(len(data), config.batch_size, epochs, generator, optimizer, loss_of)
    for epoch, last_epoch_loss in enumerate(passes, start=1):
        if on_epoch is not None:
            on_epoch(epoch, last_epoch_loss)
    model.eval()
    return FitResult(epochs=epochs, final_loss=last_epoch_loss)


@torch.inference_mode()
def prediction_error(model: DeltaDynamicsModel, data: Transitions) -> float:
    """Mean Euclidean distance between predicted and real next states (state units)."""
    device = model.input_mean.device
    predicted = model.predict_next(data.states.to(device), data.actions.to(device))
    error = torch.linalg.vector_norm(predicted - data.next_states.to(device), dim=-1)
    return float(error.mean())
