"""The dynamics model in the form the planners call it: normalisation folded in, optionally int8.

A planner calls the model H times per real step on K or more rows, so the planning form strips
everything but the arithmetic from :meth:`DeltaDynamicsModel.predict_next`:

- the input z-normalisation is folded into the first layer, ``W1·((x − μ)/σ) + b1 =
  (W1/σ)·x + (b1 − (W1/σ)·μ)``, and the output de-normalisation into the last,
  ``scale·(W·h + b) + m = (scale·W)·h + (scale·b + m)``: four element-wise passes fewer per call;
- ReLUs run in place on each layer's output;
- ``precision="int8"`` quantises the hidden-to-hidden layers (the 500×500 ones, which hold almost
  all of the arithmetic) to int8 weights (per output channel) with dynamic int8 activations, run
  by torch's fbgemm kernels (AVX-512 VNNI on this machine). First and last layers stay float32:
  they are thin, and quantising them costs more than it saves (so with a single hidden layer
  int8 changes nothing). int8 approximates the float32 model; ``benchmarks/planner.py``
  measures how often it changes the planner's choice.

The planning form is a copy: :meth:`PlanningModel.refresh` re-derives it after every fit. It lives
on the model's device (int8 is CPU only).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Literal

import torch
from torch import Tensor, nn

from mbtrpo.dynamics import DeltaDynamicsModel

Precision = Literal["float32", "int8"]


def _linear_layers(model: DeltaDynamicsModel) -> list[nn.Linear]:
    return [layer for layer in model.network if isinstance(layer, nn.Linear)]


def _int8_linear(weight: Tensor, bias: Tensor) -> Callable[[Tensor], Tensor]:
    """A Linear with int8 per-channel weights and dynamic int8 activations (CPU only)."""
    from torch.ao import quantization

    layer = nn.Linear(weight.shape[1], weight.shape[0])
    with torch.no_grad():
        layer.weight.copy_(weight)
        layer.bias.copy_(bias)
    with warnings.catch_warnings():
        # torch.ao.quantization is marked deprecated in favour of torchao, but it is what carries
        # fbgemm's dynamic int8 Linear in the pinned torch 2.13 (tests/test_planning_model.py
        # fails loudly if a torch upgrade removes it).
        warnings.simplefilter("ignore")
        quantised: Callable[[Tensor], Tensor] = quantization.quantize_dynamic(  # type: ignore[no-untyped-call]
            nn.Sequential(layer).eval(), {nn.Linear: quantization.per_channel_dynamic_qconfig}
        )
    return quantised


class PlanningModel:
    """``predict_next`` of a :class:`DeltaDynamicsModel`, rebuilt for speed at each refresh.

    Args:
        model: the trained model (its weights are read, never changed).
        precision: ``"float32"`` (the model's own arithmetic, rounding aside) or ``"int8"``.
    """

    def __init__(self, model: DeltaDynamicsModel, precision: Precision = "float32") -> None:
        if precision not in ("float32", "int8"):
            raise ValueError(f"unknown planning precision {precision!r}")
        if precision == "int8" and model.input_mean.device.type != "cpu":
            raise ValueError("int8 planning runs on the CPU only")
        self.model = model
        self.precision = precision
        self._first_weight = torch.empty(0)
        self._first_bias = torch.empty(0)
        self._hidden: list[Callable[[Tensor], Tensor]] = []
        self._last_weight = torch.empty(0)
        self._last_bias = torch.empty(0)
        self.refresh()

    @torch.no_grad()
    def refresh(self) -> None:
        """Re-derive the planning form from the model's current weights and statistics."""
        model = self.model
        # hidden_sizes has at least one entry, so there are at least two Linear layers.
        first, *hidden, last = _linear_layers(model)
        scaled = first.weight / model.input_std  # [H1, S + A]: divides each input column
        self._first_weight = scaled.t().contiguous()  # [S + A, H1], for addmm
        self._first_bias = first.bias - scaled @ model.input_mean
        self._hidden = [
            _int8_linear(layer.weight, layer.bias)
            if self.precision == "int8"
            else _float_linear(layer.weight.t().contiguous(), layer.bias.clone())
            for layer in hidden
        ]
        scale = model.delta_scale
        self._last_weight = (scale.unsqueeze(1) * last.weight).t().contiguous()  # [Hn, S]
        self._last_bias = scale * last.bias + model.delta_mean

    @torch.inference_mode()
    def predict_next(self, state: Tensor, action: Tensor) -> Tensor:
        """Predicted next state for ``state[B, S]``, ``action[B, A]`` -> [B, S]."""
        inputs = torch.cat((state, action), dim=-1)
        hidden = torch.addmm(self._first_bias, inputs, self._first_weight).relu_()
        for layer in self._hidden:
            hidden = layer(hidden).relu_()
        return torch.addmm(self._last_bias, hidden, self._last_weight).add_(state)


def _float_linear(weight_t: Tensor, bias: Tensor) -> Callable[[Tensor], Tensor]:
    """``x -> x @ weight_t + bias`` for ``weight_t[in, out]``."""

    def linear(inputs: Tensor) -> Tensor:
        return torch.addmm(bias, inputs, weight_t)

    return linear
