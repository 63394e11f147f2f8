"""ACORD's discriminators: one network per behaviour parameter, W_j(s_i) -> [0, 1].

The paper's loss (Eq. 1) fixes neither the sign nor the position of the k -> feature map, and a
free MLP was seen to flip its sign between updates, so that a slider meant "more" one day and
"less" the next. Here every discriminator is **monotone by construction** in the direction the
user declared: its weights are the softplus of free parameters (never negative), its hidden
activations are increasing (tanh) and its output is a sigmoid, so ``W(x)`` is non-decreasing in
``direction * x`` for *any* parameter values. Training can still move and stretch the map, but
it cannot turn it round.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

__all__ = [
    "ROW_BLOCK",
    "SLOPE_INTERVALS",
    "SLOPE_WEIGHT",
    "DiscriminatorSet",
    "DiscriminatorStats",
    "FeatureDiscriminator",
    "MonotoneMLP",
    "acord_discriminator_loss",
]


#: :meth:`DiscriminatorSet.predict_rows` computes batches of whole blocks of this many rows:
#: torch's elementwise loops take two SIMD vectors a step (16 float32 on AVX2, 32 on
#: AVX-512) and a remainder by scalar code, whose sigmoid could differ in its last bit.
ROW_BLOCK = 32
#: Equal intervals of a feature's declared range over which the ``min_slope`` floor holds.
SLOPE_INTERVALS = 10
#: Weight of the slope-floor term. On a compressed map Eq. 1's range term pulls the other way
#: (steepening W over the states visited spreads it over the batch); at weight 1 the range
#: term won and W stayed flat at the ends, at 10 the floor holds (tests/policies/test_acord.py).
SLOPE_WEIGHT = 10.0


def _inverse_softplus(y: torch.Tensor) -> torch.Tensor:
    # log(exp(y) - 1), written with expm1 so that small targets stay accurate.
    return torch.log(torch.expm1(y))


class MonotoneMLP(nn.Module):
    """An MLP whose output is non-decreasing in every input, for any parameter values.

    Each weight matrix is ``softplus(raw)`` (element-wise non-negative) and the hidden
    activation is tanh (strictly increasing), so every layer is a non-decreasing map and so is
    their composition. The last layer returns a logit (no activation).

    :param in_features: Number of inputs.
    :param hidden_sizes: Width of each hidden layer.
    :param init_gain: Scale of the initial weights; ``W_l ~ gain / fan_in * U(0.5, 1.5)`` keeps
        pre-activations of order ``gain`` so that tanh units start neither flat nor saturated.
    :param generator: Optional torch generator for the initialisation (reproducible builds).
    """

    def __init__(
        self,
        in_features: int = 1,
        hidden_sizes: Sequence[int] = (64, 64),
        init_gain: float = 2.0,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        if in_features < 1:
            raise ValueError(f"in_features must be >= 1, got {in_features}")
        if any(int(h) < 1 for h in hidden_sizes):
            raise ValueError(f"hidden sizes must be >= 1, got {list(hidden_sizes)}")
        sizes = [in_features, *(int(h) for h in hidden_sizes), 1]
        self.in_features = in_features
        self.hidden_sizes = tuple(int(h) for h in hidden_sizes)
        self.raw_weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            scale = init_gain / fan_in
            target = scale * (0.5 + torch.rand(fan_out, fan_in, generator=generator))
            self.raw_weights.append(nn.Parameter(_inverse_softplus(target)))
            # Biases spread over about +-gain place the tanh "knees" across the normalised input
            # range [-1, 1], like the knots of a monotone spline.
            bias = init_gain * (2.0 * torch.rand(fan_out, generator=generator) - 1.0) * 0.5
            self.biases.append(nn.Parameter(bias))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n_layers = len(self.raw_weights)
        for index, (raw, bias) in enumerate(zip(self.raw_weights, self.biases, strict=True)):
            x = F.linear(x, F.softplus(raw), bias)
            if index < n_layers - 1:
                x = torch.tanh(x)
        return x

    def layers(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Each layer's (weight, bias), the weight the softplus of its free parameter: what
        :meth:`forward` applies, for a caller that applies them itself."""
        return [
            (F.softplus(raw), bias) for raw, bias in zip(self.raw_weights, self.biases, strict=True)
        ]


class FeatureDiscriminator(nn.Module):
    """``W_j``: maps one behaviour-feature value to a predicted ``k_j`` in [0, 1].

    The raw feature is normalised with the user's physical range hint to about [-1, 1],
    multiplied by ``direction`` and fed to a :class:`MonotoneMLP`, then a sigmoid. With
    ``direction=+1`` the prediction can only rise with the feature ("k up = feature up");
    with ``-1`` it can only fall.

    :param low: Lower end of the feature's expected physical range (normalisation only; values
        outside it are still accepted).
    :param high: Upper end of that range; must be greater than ``low``.
    :param direction: +1 or -1, the declared sign of the k -> feature map.
    :param hidden_sizes: Hidden layer widths of the monotone MLP.
    :param init_gain: See :class:`MonotoneMLP`.
    :param generator: Optional torch generator for the initialisation.
    """

    def __init__(
        self,
        low: float,
        high: float,
        direction: int = 1,
        hidden_sizes: Sequence[int] = (64, 64),
        init_gain: float = 2.0,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        if not (math.isfinite(low) and math.isfinite(high)) or not high > low:
            raise ValueError(f"need finite low < high for the feature range, got [{low}, {high}]")
        if direction not in (1, -1):
            raise ValueError(f"direction must be +1 or -1, got {direction!r}")
        self.low, self.high, self.direction = float(low), float(high), int(direction)
        self.net = MonotoneMLP(1, hidden_sizes, init_gain=init_gain, generator=generator)

    def normalise(self, values: torch.Tensor) -> torch.Tensor:
        scaled = 2.0 * (values - self.low) / (self.high - self.low) - 1.0
        return self.direction * scaled

    def logits(self, values: torch.Tensor) -> torch.Tensor:
        """Pre-sigmoid output for a batch of shape (B,); returns shape (B,)."""
        return self.net(self.normalise(values).unsqueeze(-1)).squeeze(-1)

    def forward(self, values: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.logits(values))


def acord_discriminator_loss(
    prediction: torch.Tensor, k: torch.Tensor, range_eps: float = 1e-2
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Eq. 1 of the paper: ``MSE(W, k) + 1 / (|max W - min W| + eps)`` over one batch.

    :param prediction: Discriminator outputs for a batch, shape (B,).
    :param k: The k values those states were collected under, shape (B,).
    :param range_eps: The paper's epsilon; it bounds the range term by ``1 / eps``.
    :return: (loss, mse, range) with range = max W - min W on the batch.
    """
    mse = F.mse_loss(prediction, k)
    spread = prediction.max() - prediction.min()
    loss = mse + 1.0 / (spread.abs() + range_eps)
    return loss, mse, spread


@dataclass(frozen=True)
class DiscriminatorStats:
    """What one update of the discriminators did (means over its gradient steps)."""

    loss: tuple[float, ...]
    mse: tuple[float, ...]
    spread: tuple[float, ...]


class DiscriminatorSet(nn.Module):
    """All of ACORD's discriminators, one per behaviour feature, with their optimiser.

    :param ranges: (low, high) physical range hint per feature.
    :param directions: +1/-1 per feature (see :class:`FeatureDiscriminator`).
    :param hidden_sizes: Hidden widths of every discriminator (the original code: 256-256; a
        calibration run: 64-64, which is cheaper for per-batch relabelling).
    :param learning_rate: Adam step size (the original code: 1e-4).
    :param range_eps: Epsilon of the range term of Eq. 1.
    :param anchor_weight: Weight of an optional term that pins each map's ends to the feature's
        declared physical range: ``(W(low) - 0)^2 + (W(high) - 1)^2`` (reversed for direction
        -1). Eq. 1 alone fixes neither where the map sits nor how far it spreads, so a policy
        can push a feature far past its physical range (a brush held above the paper for half
        the slider); 0 (the default) is the paper's Eq. 1 unchanged.
    :param min_slope: Floor on each map's rise across its declared range, as a share of the
        straight line's: over every one of :data:`SLOPE_INTERVALS` equal intervals of
        [low, high], W must rise by at least ``min_slope / SLOPE_INTERVALS`` (in the declared
        direction), else the term ``mean relu(1 - rise / floor)^2`` (1 per flat interval) is
        added with weight :data:`SLOPE_WEIGHT`. Why: with only the ends anchored, a steep
        sigmoid meets Eq. 1 and the anchors while it is flat near both ends (W = 0.01 at
        2.4 mm of a 0.5-10 mm axis), so k = 0 is already matched at 2.4 mm and a quarter of
        the axis is never used. 0 (the default): off; 1 would force the
        straight line between the anchors.
    :param init_gain: Initial weight scale, see :class:`MonotoneMLP`.
    :param seed: Seed for the initial weights; ``None`` uses torch's global generator.
    :param device: Torch device.
    """

    def __init__(
        self,
        ranges: Sequence[tuple[float, float]],
        directions: Sequence[int],
        hidden_sizes: Sequence[int] = (64, 64),
        learning_rate: float = 1e-4,
        range_eps: float = 1e-2,
        anchor_weight: float = 0.0,
        min_slope: float = 0.0,
        init_gain: float = 2.0,
        seed: int | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__()
        if len(ranges) != len(directions) or not ranges:
            raise ValueError("need one (low, high) range and one direction per feature, >= 1")
        generator = torch.Generator().manual_seed(seed) if seed is not None else None
        self.discriminators = nn.ModuleList(
            FeatureDiscriminator(lo, hi, d, hidden_sizes, init_gain, generator)
            for (lo, hi), d in zip(ranges, directions, strict=True)
        )
        self.hidden_sizes = tuple(int(h) for h in hidden_sizes)
        self.learning_rate = float(learning_rate)
        self.range_eps = float(range_eps)
        self.anchor_weight = float(anchor_weight)
        if not 0.0 <= min_slope <= 1.0:
            raise ValueError(f"min_slope must be in [0, 1], got {min_slope}")
        self.min_slope = float(min_slope)
        # Per feature, the grid the slope floor is checked on, ordered so that W should rise
        # along it (reversed for direction -1).
        grid = torch.linspace(0.0, 1.0, SLOPE_INTERVALS + 1)
        self._slope_x = torch.stack(
            [
                lo + (hi - lo) * (grid if d > 0 else grid.flip(0))
                for (lo, hi), d in zip(ranges, directions, strict=True)
            ],
            dim=-1,
        ).float()
        # Per feature: the inputs (low, high) and the outputs W should give there.
        self._anchor_x = torch.tensor(
            [[lo for lo, _ in ranges], [hi for _, hi in ranges]], dtype=torch.float32
        )
        self._anchor_w = torch.tensor(
            [
                [0.0 if d > 0 else 1.0 for d in directions],
                [1.0 if d > 0 else 0.0 for d in directions],
            ]
        )
        # (the parameters, their versions, the layers made from them): see _layers
        self._layers_cache: (
            tuple[list[nn.Parameter], list[int], list[list[tuple[torch.Tensor, torch.Tensor]]]]
            | None
        ) = None
        # (per dtype: each feature's low, high - low and direction, as a column): see
        # _normalise_all
        self._normalisers: dict[
            torch.dtype, tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]
        ] = {}
        self._device: torch.device | None = None
        # (batch rows, rows computed, threads, dtype) -> whether a batch of those rows gives
        # each row the whole batch's bits: see predict_rows
        self._row_probes: dict[tuple[int, int, int, np.dtype], bool] = {}
        self.register_load_state_dict_post_hook(_forget_layers)
        self.to(device)
        self.optimizer = torch.optim.Adam(self.parameters(), lr=self.learning_rate)

    @property
    def n_features(self) -> int:
        return len(self.discriminators)

    @property
    def device(self) -> torch.device:
        if self._device is None:
            self._device = next(self.parameters()).device
        return self._device

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """Predicted k for a batch of feature vectors: (B, m) -> (B, m) in [0, 1].

        Without gradients (the relabelling of every replay batch, once per SAC update) it
        takes :meth:`_predict`'s shorter way to the same numbers, to the bit."""
        if not torch.is_grad_enabled():
            return self._predict(features)
        columns = [disc(features[:, j]) for j, disc in enumerate(self.discriminators)]
        return torch.stack(columns, dim=-1)

    def _predict(self, features: torch.Tensor) -> torch.Tensor:
        """:meth:`forward`'s operations in the same order on the same numbers, without the
        modules' calls: each layer's weight (the softplus of its parameter) made once per
        change of the parameters rather than once per batch, ``F.linear``'s own ``addmm``
        called with that weight's transpose, every activation computed in place."""
        normalised = self._normalise_all(features)
        if normalised is None:
            inputs = [
                disc.normalise(features[:, j]).unsqueeze(-1)
                for j, disc in enumerate(self._features())
            ]
        else:
            inputs = normalised.unsqueeze(-1).unbind(0)
        return self._forward_inputs(inputs)

    def _forward_inputs(self, inputs: Sequence[torch.Tensor]) -> torch.Tensor:
        """:meth:`_predict`'s layers on each feature's normalised column (B, 1)."""
        columns = []
        for x, layers in zip(inputs, self._layers(), strict=True):
            *hidden, (weight_t, bias) = layers
            for hidden_t, hidden_bias in hidden:
                x = torch.addmm(hidden_bias, x, hidden_t).tanh_()
            columns.append(torch.addmm(bias, x, weight_t).sigmoid_())
        return torch.cat(columns, dim=-1)

    def predict_rows(self, features: np.ndarray, needed: np.ndarray) -> np.ndarray:
        """:meth:`forward` without gradients of a batch (B, m) whose rows flagged in ``needed``
        come back with the whole batch's bits, the others as 0. Only those rows are computed
        (normalised by numpy: IEEE arithmetic, as torch's), padded to whole :data:`ROW_BLOCK`
        rows: each row's arithmetic is its own, but a matrix product's kernel may depend on
        the row count, so each (batch, rows, threads, dtype) is probed once per process
        against :meth:`_predict` of the whole batch; where a bit differs, whole batches."""
        with torch.inference_mode():
            return self._predict_rows(features, needed)

    def _predict_rows(self, features: np.ndarray, needed: np.ndarray) -> np.ndarray:
        rows = np.flatnonzero(needed)
        n, size = len(features), -(-len(rows) // ROW_BLOCK) * ROW_BLOCK
        if n % ROW_BLOCK or size >= n:
            return self._predict(torch.from_numpy(features)).numpy()
        out = np.zeros(features.shape, features.dtype)
        if size == 0:
            return out
        padded = np.zeros(size, np.intp)  # padding: copies of row 0, computed and dropped
        padded[: len(rows)] = rows
        part = features.take(padded, axis=0)
        normalised = self._normalise_rows(part)
        if normalised is None:
            part = self._predict(torch.from_numpy(part)).numpy()
        else:
            inputs = torch.from_numpy(normalised).unsqueeze(-1).unbind(0)
            part = self._forward_inputs(inputs).numpy()
        key = (n, size, torch.get_num_threads(), features.dtype)
        same = self._row_probes.get(key)
        if same is None:
            whole = self._predict(torch.from_numpy(features)).numpy()
            bits = np.dtype(f"u{features.dtype.itemsize}")
            same = bool(np.array_equal(whole[rows].view(bits), part[: len(rows)].view(bits)))
            self._row_probes[key] = same
            if not same:
                return whole
        if not same:
            return self._predict(torch.from_numpy(features)).numpy()
        out[rows] = part[: len(rows)]
        return out

    def _normalise_rows(self, features: np.ndarray) -> np.ndarray | None:
        """:meth:`_normalise_all` by numpy, (B, m) -> (m, B) C-contiguous (or ``None``)."""
        if features.dtype not in (np.float32, np.float64):
            return None
        low, span, direction = self._normaliser_constants(torch.from_numpy(features[:0]))
        scaled = 2.0 * (features.T.copy() - low.numpy()) / span.numpy() - 1.0
        return scaled if direction is None else scaled * direction.numpy()

    def _normalise_all(self, features: torch.Tensor) -> torch.Tensor | None:
        """Every feature's :meth:`FeatureDiscriminator.normalise` at once, (B, m) -> (m, B),
        each row contiguous, the same operations on the same numbers (a direction of +1 for
        every feature multiplies nothing: x * 1.0 is x, to the bit); ``None`` for a dtype
        other than float32 and float64 (whose arithmetic on a Python number is not that on a
        tensor of the dtype)."""
        if features.dtype not in (torch.float32, torch.float64):
            return None
        low, span, direction = self._normaliser_constants(features)
        scaled = 2.0 * (features.t().contiguous() - low) / span - 1.0
        return scaled if direction is None else scaled * direction

    def _normaliser_constants(
        self, features: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """Each feature's low, high - low and direction (``None`` where every direction is
        +1) as a column of ``features``' dtype, made once per dtype."""
        constants = self._normalisers.get(features.dtype)
        if constants is None:
            discs = self._features()

            def column(values: list[float]) -> torch.Tensor:
                return torch.tensor(values, dtype=features.dtype, device=features.device)[:, None]

            directions = [float(d.direction) for d in discs]
            constants = (
                column([d.low for d in discs]),
                column([d.high - d.low for d in discs]),
                None if all(d == 1.0 for d in directions) else column(directions),
            )
            self._normalisers[features.dtype] = constants
        return constants

    def _layers(self) -> list[list[tuple[torch.Tensor, torch.Tensor]]]:
        """Every discriminator's :meth:`MonotoneMLP.layers`, each weight transposed (as
        ``F.linear`` hands it to ``addmm``), made again when a parameter has changed (an
        optimiser step or other in-place change bumps its version; a loaded state
        (:func:`_forget_layers`) or a move or cast (:meth:`_apply`) drops them)."""
        cache = self._layers_cache
        if cache is not None:
            parameters, versions, layers = cache
            if all(p._version == v for p, v in zip(parameters, versions, strict=True)):
                return layers
        parameters = list(self.parameters())
        with torch.no_grad():
            layers = [
                [(weight.t(), bias) for weight, bias in disc.net.layers()]
                for disc in self._features()
            ]
        self._layers_cache = (parameters, [p._version for p in parameters], layers)
        return layers

    def _features(self) -> list[FeatureDiscriminator]:
        return [cast(FeatureDiscriminator, disc) for disc in self.discriminators]

    def _apply(self, fn: Any, recurse: bool = True) -> DiscriminatorSet:
        # A move or a cast (to(), double()...): what was made from the parameters goes.
        self._layers_cache, self._normalisers, self._device = None, {}, None
        self._row_probes = {}
        return super()._apply(fn, recurse)

    def train_step(
        self, features: torch.Tensor, k: torch.Tensor, gradient_steps: int = 1
    ) -> DiscriminatorStats:
        """Minimise Eq. 1 for every discriminator on one batch (B, m) of features and k."""
        features = features.to(self.device, torch.float32)
        k = k.to(self.device, torch.float32)
        m = self.n_features
        sums = torch.zeros(3, m)
        self.train()
        for _ in range(gradient_steps):
            prediction = self(features)
            total = prediction.new_zeros(())
            terms: list[torch.Tensor] = []
            for j in range(m):
                loss, mse, spread = acord_discriminator_loss(
                    prediction[:, j], k[:, j], self.range_eps
                )
                total = total + loss
                terms += (loss, mse, spread)
            with torch.no_grad():  # (loss, mse, range) per feature, one copy a step
                sums += torch.stack(terms).reshape(m, 3).t().cpu()
            if self.anchor_weight > 0:
                at_ends = self(self._anchor_x.to(self.device))
                total = (
                    total
                    + self.anchor_weight * ((at_ends - self._anchor_w.to(self.device)) ** 2).sum()
                )
            if self.min_slope > 0:
                total = total + self.slope_penalty()
            self.optimizer.zero_grad(set_to_none=True)
            total.backward()
            self.optimizer.step()
        self.eval()
        means = sums / max(gradient_steps, 1)
        return DiscriminatorStats(
            loss=tuple(means[0].tolist()),
            mse=tuple(means[1].tolist()),
            spread=tuple(means[2].tolist()),
        )

    def slope_penalty(self) -> torch.Tensor:
        """The ``min_slope`` term (with its weight), summed over features; 0 where every
        interval rises enough."""
        values = self(self._slope_x.to(self.device))  # (intervals + 1, m)
        rise = values[1:] - values[:-1]
        floor = self.min_slope / SLOPE_INTERVALS
        return SLOPE_WEIGHT * (F.relu(1.0 - rise / floor) ** 2).mean(dim=0).sum()

    def training_state(self) -> dict[str, Any]:
        """Weights and optimiser state: only tensors and numbers (loadable with weights_only)."""
        return {"model": self.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_training_state(self, state: Mapping[str, Any]) -> None:
        self.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])

    def architecture(self) -> dict[str, Any]:
        """Everything needed to rebuild an empty set with the same shapes (JSON-able)."""
        return {
            "type": "monotone-mlp-sigmoid",
            "hidden_sizes": list(self.hidden_sizes),
            "ranges": [[d.low, d.high] for d in self.discriminators],
            "directions": [d.direction for d in self.discriminators],
            "range_eps": self.range_eps,
        }


def _forget_layers(module: nn.Module, incompatible_keys: Any) -> None:
    """After a state is loaded into a :class:`DiscriminatorSet` (perhaps as new parameters,
    ``assign=True``), its layers are made again from the loaded ones."""
    if isinstance(module, DiscriminatorSet):
        module._layers_cache = None
