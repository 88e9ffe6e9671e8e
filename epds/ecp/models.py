"""The paper's Bi-LSTM and the vanilla RNN it is compared with, and their training loop.

Both read an input sequence (B, len_in, F) and end, as the paper describes, with the hidden
states of every time step flattened through one linear layer into len_pred vbat values. The
Bi-LSTM concatenates the forward and backward hidden states (the paper's
h_t = [h_fwd ; h_bwd]); the RNN has the same layers and head but one direction and no gates.

Training minimises the mean squared error over the target samples that exist (a window near
the end of a segment has fewer than len_pred), with Adam, gradient clipping, and early
stopping on validation flights: the weights of the best validation epoch are kept.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from epds.ecp.data import MODEL_KINDS, TrainingArrays
from epds.core.errors import ConfigError


def configure_torch(threads: int) -> None:
    """Intra-op threads from the configuration (the reference machine has two cores)."""
    torch.set_num_threads(threads)


class SequenceModel(nn.Module):
    """Recurrent encoder over the input window, flattened into a linear head."""

    def __init__(self, kind: str, n_inputs: int, len_in: int, len_pred: int, hidden: int, layers: int):
        super().__init__()
        if kind not in MODEL_KINDS:
            raise ConfigError(f"model kind '{kind}' is unknown; choose one of {list(MODEL_KINDS)}")
        self.kind = kind
        self.len_in = len_in
        self.len_pred = len_pred
        if kind == "bilstm":
            self.encoder = nn.LSTM(n_inputs, hidden, num_layers=layers, batch_first=True, bidirectional=True)
            width = 2 * hidden
        else:
            self.encoder = nn.RNN(n_inputs, hidden, num_layers=layers, batch_first=True, nonlinearity="tanh")
            width = hidden
        self.head = nn.Linear(len_in * width, len_pred)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        states, _ = self.encoder(x)
        return self.head(states.reshape(states.shape[0], -1))


def build_model(kind: str, n_inputs: int, len_in: int, len_pred: int, hidden: int, layers: int,
                seed: int) -> SequenceModel:
    """A freshly initialised model; the seed fixes the initial weights."""
    torch.manual_seed(seed)
    return SequenceModel(kind, n_inputs, len_in, len_pred, hidden, layers)


@dataclass
class TrainResult:
    model: SequenceModel
    history: list[dict] = field(default_factory=list)
    best_epoch: int = 0
    best_val_loss: float = float("inf")
    seconds: float = 0.0
    windows: int = 0


def masked_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    weight = mask.to(pred.dtype)
    return torch.sum(weight * (pred - target) ** 2) / torch.clamp(weight.sum(), min=1.0)


def train_model(model: SequenceModel, train: TrainingArrays, val: TrainingArrays, *, lr: float,
                epochs: int, patience: int, batch_size: int, grad_clip: float, seed: int,
                threads: int, max_train_windows: int, augment=None, log=None) -> TrainResult:
    """Fit ``model`` in place; keep the weights of the epoch with the best validation loss.

    ``augment`` (an :class:`epds.ecp.augment.Augmentation`) randomises every training batch
    afresh; validation windows are scored as they are.
    """
    if len(train.x) == 0:
        raise ConfigError("no training windows: the training segments are shorter than len_in")
    if len(val.x) == 0:
        raise ConfigError("no validation windows: the validation segments are shorter than len_in")
    configure_torch(threads)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    x, y, m = (torch.from_numpy(a) for a in (train.x, train.y, train.mask))
    vx, vy, vm = (torch.from_numpy(a) for a in (val.x, val.y, val.mask))
    optimiser = torch.optim.Adam(model.parameters(), lr=lr)
    result = TrainResult(model=model, windows=len(x))
    best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    start = time.perf_counter()
    best_state = _fit(model, optimiser, result, best_state, x, y, m, (vx, vy, vm), rng, epochs=epochs,
                      patience=patience, batch_size=batch_size, grad_clip=grad_clip,
                      max_train_windows=max_train_windows, augment=augment, log=log)
    model.load_state_dict(best_state)
    model.eval()
    result.seconds = time.perf_counter() - start
    return result


def _fit(model, optimiser, result, best_state, x, y, m, val, rng, *, epochs, patience, batch_size,
         grad_clip, max_train_windows, augment, log):
    """The epoch loop of :func:`train_model`; returns the best weights."""
    vx, vy, vm = val
    stale = 0
    for epoch in range(1, epochs + 1):
        model.train()
        order = rng.permutation(len(x))[:max_train_windows]
        total, count = 0.0, 0
        for lo in range(0, len(order), batch_size):
            idx = torch.from_numpy(order[lo:lo + batch_size])
            xb, yb = x[idx], y[idx]
            if augment is not None:
                xb, yb = (torch.from_numpy(a) for a in augment.apply(xb.numpy(), yb.numpy(), rng))
            optimiser.zero_grad()
            loss = masked_mse(model(xb), yb, m[idx])
            loss.backward()
            if grad_clip > 0:
                nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
            optimiser.step()
            total += loss.item() * len(idx)
            count += len(idx)
        val_loss = evaluate_loss(model, vx, vy, vm, batch_size)
        record = {"epoch": epoch, "train_loss": total / max(count, 1), "val_loss": val_loss}
        result.history.append(record)
        if log:
            log(record)
        if val_loss < result.best_val_loss:
            result.best_val_loss, result.best_epoch, stale = val_loss, epoch, 0
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        else:
            stale += 1
            if stale >= patience:
                break
    return best_state


@torch.no_grad()
def evaluate_loss(model: SequenceModel, x: torch.Tensor, y: torch.Tensor, m: torch.Tensor,
                  batch_size: int) -> float:
    model.eval()
    total, weight = 0.0, 0.0
    for lo in range(0, len(x), batch_size):
        pred = model(x[lo:lo + batch_size])
        mask = m[lo:lo + batch_size].to(pred.dtype)
        total += float(torch.sum(mask * (pred - y[lo:lo + batch_size]) ** 2))
        weight += float(mask.sum())
    return total / max(weight, 1.0)


@torch.no_grad()
def run_model(model: SequenceModel, x: np.ndarray, batch_size: int = 4096) -> np.ndarray:
    """Model outputs (N, len_pred) for inputs (N, len_in, F), in batches."""
    model.eval()
    out = [model(torch.from_numpy(np.ascontiguousarray(x[lo:lo + batch_size], dtype=np.float32))).numpy()
           for lo in range(0, len(x), batch_size)]
    return np.concatenate(out) if out else np.zeros((0, model.len_pred), dtype=np.float32)
