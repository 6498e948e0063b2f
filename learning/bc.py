"""Behaviour cloning baseline: a small MLP from observations to the next reference.

Trained with scikit-learn's ``MLPRegressor`` on z-scored inputs/targets; the targets are the
control dimensions ``lookahead`` samples ahead plus the demonstration phase (so the runner can
release at φ ≈ 1). The network is stored as plain arrays and evaluated in NumPy (ReLU hidden
layers, identity output), so saving needs no pickle.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learning.basis import phase_grid
from learning.errors import ConfigError, DimensionNameError, ModelFileError, ShapeError
from learning.modelio import load_model_file, require, save_model_file
from learning.policy import PolicyOutput, check_step


@dataclass(frozen=True, kw_only=True)
class BCModel:
    """A trained MLP ``x ↦ [next controls, phase]`` with its input/output scalers."""

    observed: tuple[str, ...]
    """Input dimension names, in the order of the policy input."""
    controls: tuple[str, ...]
    """Output control dimension names."""
    coefs: tuple[np.ndarray, ...]
    """Layer weight matrices, shapes (n_in, h1), …, (h_k, n_out)."""
    intercepts: tuple[np.ndarray, ...]
    """Layer biases, shapes (h1,), …, (n_out,)."""
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray

    @classmethod
    def fit(
        cls,
        demos: Sequence[np.ndarray],
        *,
        dim_names: Sequence[str],
        observed: Sequence[str],
        controls: Sequence[str],
        lookahead: int = 1,
        hidden: tuple[int, ...] = (64, 64),
        max_iter: int = 100,
        max_samples: int = 8_000,
        seed: int = 0,
    ) -> BCModel:
        """Fit on demonstrations (each shape (T_i, D) with columns ``dim_names``).

        ``lookahead`` [samples] ≥ 1: the target is the control ``lookahead`` samples ahead.
        """
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.neural_network import MLPRegressor

        if lookahead < 1:
            raise ConfigError(f"lookahead: expected >= 1 sample, got {lookahead}")
        lookup = {n: i for i, n in enumerate(dim_names)}
        missing = [n for n in [*observed, *controls] if n not in lookup]
        if missing:
            raise DimensionNameError(f"BC: expected names among dim_names, got unknown {missing}")
        oi = [lookup[n] for n in observed]
        ci = [lookup[n] for n in controls]
        Xs, Ys = [], []
        for k, Y in enumerate(demos):
            Y = np.asarray(Y, dtype=float)
            if Y.ndim != 2 or Y.shape[1] != len(dim_names) or Y.shape[0] < 2:
                raise ShapeError(
                    f"demo {k}: expected shape (T >= 2, {len(dim_names)}), got {Y.shape}"
                )
            nxt = np.minimum(np.arange(Y.shape[0]) + lookahead, Y.shape[0] - 1)
            Xs.append(Y[:, oi])
            Ys.append(np.column_stack([Y[nxt][:, ci], phase_grid(Y.shape[0])]))
        X, T = np.concatenate(Xs), np.concatenate(Ys)
        rng = np.random.default_rng(seed)
        if X.shape[0] > max_samples:
            keep = rng.choice(X.shape[0], size=max_samples, replace=False)
            X, T = X[keep], T[keep]
        xm, xs = X.mean(0), X.std(0) + 1e-9
        ym, ys = T.mean(0), T.std(0) + 1e-9
        net = MLPRegressor(
            hidden_layer_sizes=hidden, max_iter=max_iter, random_state=seed, early_stopping=False,
            learning_rate_init=1e-3, batch_size=256,
        )  # fmt: skip
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            net.fit((X - xm) / xs, (T - ym) / ys)
        return cls(
            observed=tuple(observed), controls=tuple(controls),
            coefs=tuple(np.asarray(c, float) for c in net.coefs_),
            intercepts=tuple(np.asarray(b, float) for b in net.intercepts_),
            x_mean=xm, x_std=xs, y_mean=ym, y_std=ys,
        )  # fmt: skip

    def predict(self, x: np.ndarray) -> np.ndarray:
        """[controls, phase] for x of shape (n, len(observed)); shape (n, n_controls + 1)."""
        h = (np.atleast_2d(x) - self.x_mean) / self.x_std
        for k, (W, b) in enumerate(zip(self.coefs, self.intercepts, strict=True)):
            h = h @ W + b
            if k < len(self.coefs) - 1:
                np.maximum(h, 0.0, out=h)
        y: np.ndarray = h * self.y_std + self.y_mean
        return y

    def save(self, path: str | Path) -> Path:
        arrays = {f"coef_{k}": c for k, c in enumerate(self.coefs)}
        arrays |= {f"intercept_{k}": b for k, b in enumerate(self.intercepts)}
        arrays |= {"x_mean": self.x_mean, "x_std": self.x_std, "y_mean": self.y_mean,
                   "y_std": self.y_std}  # fmt: skip
        meta = {"observed": list(self.observed), "controls": list(self.controls),
                "n_layers": len(self.coefs)}  # fmt: skip
        return save_model_file(path, kind="bc", meta=meta, arrays=arrays)

    @classmethod
    def load(cls, path: str | Path) -> BCModel:
        header, arrays = load_model_file(path, kind="bc")
        return cls.from_file_contents(path, header, arrays)

    @classmethod
    def from_file_contents(
        cls, path: str | Path, header: dict[str, Any], arrays: dict[str, np.ndarray]
    ) -> BCModel:
        require(path, header, arrays, meta={"observed": list, "controls": list, "n_layers": int},
                shapes={})  # fmt: skip
        L = header["n_layers"]
        n_in, n_out = len(header["observed"]), len(header["controls"]) + 1
        shapes: dict[str, tuple[int | None, ...]] = {}
        for k in range(L):
            shapes[f"coef_{k}"] = (n_in if k == 0 else None, n_out if k == L - 1 else None)
            shapes[f"intercept_{k}"] = (n_out if k == L - 1 else None,)
        shapes |= {"x_mean": (n_in,), "x_std": (n_in,), "y_mean": (n_out,), "y_std": (n_out,)}
        require(path, header, arrays, meta={}, shapes=shapes)
        coefs = tuple(arrays[f"coef_{k}"].astype(float) for k in range(L))
        ints = tuple(arrays[f"intercept_{k}"].astype(float) for k in range(L))
        for k in range(L - 1):
            if coefs[k].shape[1] != coefs[k + 1].shape[0] or ints[k].shape != (coefs[k].shape[1],):
                raise ModelFileError(
                    f"{path}: expected chained layer shapes, got layer {k} mismatch"
                )
        return cls(
            observed=tuple(header["observed"]), controls=tuple(header["controls"]), coefs=coefs,
            intercepts=ints, x_mean=arrays["x_mean"], x_std=arrays["x_std"],
            y_mean=arrays["y_mean"], y_std=arrays["y_std"],
        )  # fmt: skip


class BCPolicy:
    """Behaviour cloning as a policy: control = MLP(y); phase_mean = the regressed phase."""

    name = "bc"

    def __init__(self, model: BCModel) -> None:
        self.model = model
        self.observed, self.controls = model.observed, model.controls
        self.inputs = self.observed

    def reset(self, *, seed: int) -> None:
        """Stateless: nothing to reset."""

    def act(self, y: np.ndarray, dt: float) -> PolicyOutput:
        y = check_step(self.name, y, len(self.observed), dt)
        out = self.model.predict(y)[0]
        return PolicyOutput(
            control=out[:-1], phase_mean=float(np.clip(out[-1], 0.0, 1.0)), phase_var=float("nan")
        )
