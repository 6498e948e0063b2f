"""Train and load models of any kind behind one interface (what the server and the CLI use).

``train(kind, demos, observe=...)`` builds the model dimensions from ``sim.dataset.Demo`` objects
(observed groups + the ``ref_pose`` controls, see :mod:`learning.features`), fits the model and
returns a :class:`TrainedModel`; ``load_model(path)`` reads any saved kind back (npz + JSON).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from learning.bc import BCModel, BCPolicy
from learning.dtw import DTWClock
from learning.enbip import EnBIP
from learning.episode import demos_teleoperated
from learning.errors import (
    ConfigError,
    DimensionNameError,
    LearningError,
    ModelFileError,
    ShapeError,
)
from learning.features import CONTROL_KEY, OBSERVE_GROUPS, DemoLike, demo_matrix
from learning.kinds import MODEL_KINDS, ModelKind
from learning.modelio import load_model_file
from learning.policy import EnBIPPolicy, Policy
from learning.promp import ProMP, ProMPPolicy
from learning.tracking import TrackingModel


@dataclass(frozen=True, kw_only=True)
class PolicySettings:
    """Run-time options of the policy a model makes."""

    ensemble_size: int | None = 60
    """EnBIP ensemble size E (None → the number of demonstrations N; beyond N the extra members
    come from the Gaussian fitted to the demonstrations). With E = N = 30 the sampled
    cross-covariances sent the phase *forward* under the paper's push in 2 of 30 trials; 60
    members held it back in both (docs/results.md); 60 is also the benchmarked size."""
    lookahead: float = 0.0
    """Control lookahead [s] (EnBIP / ProMP): references lead the phase estimate by this much.
    With R inflated (``noise_scale``) the closed loop tracks the demo speed without a lead;
    a lead makes it run faster than the demos (0.2 s: 3× in the single scene, measured)."""
    noise_scale: float = 1000.0
    """Multiplier of the observation noise R (EnBIP / ProMP). R from the basis-fit residuals of
    smooth demos is far below the closed-loop mismatch (start pose, tracking lag, internal
    forces): at 1× the EnKF explained the mismatch with its weights and the references ran
    away; 10× sufficed in the single scene but not the bimanual one (24 coupled observations);
    1000× tracked the demo speed in both and still held the phase under obstruction (measured,
    see the learning report)."""
    dtw_every: int = 5
    """ProMP + DTW: re-align every this many policy steps."""
    phase_noise_scale: float = 1.0
    """EnBIP: multiplier of the phase process noise q fitted from the demos (1: the fitted q,
    no tuning). Session 2 used 300× so that the observations alone could hold the phase under
    the paper's push; with ``tracking_hold`` the hold comes from the tracking deviation, and
    300× let the robot's own lag pull φ̇ to zero after a push at the start (4 of 5 trials
    stalled; 1× and 30×: none, docs/phase_robustness.md)."""
    velocity_reversion_s: float | Literal["demos"] | None = None
    """EnBIP: time constant τ [s] of the phase velocity's reversion to each member's prior rate;
    ``"demos"``: τ = the mean duration of the training demos (what the phase velocity is a rate
    of); None = the paper's constant-velocity transition (default since session 14: the drive
    through the demos' dwells comes from ``reference_lead_s`` instead). Reversion let the
    demonstrated rate take over again after a push or a stationary stretch drove φ̇ towards zero,
    but it biases the estimate of every execution off the demos' pace (open loop: 1.21–1.45 × the
    textbook filter's phase error, bench/phase_filter.py; docs/results.md, sessions 8–14)."""
    learned_rate: bool = False
    """EnBIP with reversion: revert φ̇ to a rate the filter learns from the observations (an
    extra state, :class:`learning.enkf.PhaseEnKF`) instead of each member's fixed prior rate.
    Off: it removes reversion's open-loop cost on the synthetic bench, but closed loop it let
    1 of 30 pushed runs on space-mouse demos stall where the fixed target let none (session 9,
    docs/results.md)."""
    tracking_hold: bool = True
    """EnBIP: hold the phase while the robot is further from its reference than the demos ever
    were at that phase (push, obstruction, jam; :mod:`learning.tracking`; extension). False: the
    paper's filter, which must read every disturbance from the observations alone."""
    velocity_range: tuple[float, float] | None = None
    """EnBIP: bound the members' phase velocity to [lo, hi] × the mean demo phase velocity
    (None = unbounded, the default since session 14). Until then (−1, 1.5): a guard against a
    runaway of the reference read at the estimate; the paced reference cannot run away (it moves
    at most at the demos' rate unless the estimate leads it), and the bound clipped the estimate
    of executions faster than 1.5 × the demos' mean pace (open loop, bench/phase_filter.py)."""
    reference_lead_s: float | None = 2.0
    """EnBIP: pace the reference phase apart from the estimate (:mod:`learning.pacer`): it runs at
    the demos' mean rate (stopped by the tracking hold), never behind the estimate and at most
    this long [s] at that rate ahead of it. None: the reference is read at the estimate (the
    paper's controller; with constant velocity a run could stall in the demos' dwell above the
    pegs, 1 of 30 on the tuning set). 1 s and 2 s gave the same 30/30 in every tuning row
    (session 14, docs/results.md)."""


SettingValue = float | bool | str | tuple[float, float] | None
"""The value type of a :class:`PolicySettings` field (``make_policy`` overrides)."""


def reversion_time_s(
    setting: float | Literal["demos"] | None, durations: np.ndarray
) -> float | None:
    """The velocity-reversion time constant τ [s] a setting means for demos of ``durations``
    [s], shape (N,): ``"demos"`` → their mean; a number or None as given."""
    if setting == "demos":
        return float(np.mean(durations))
    if isinstance(setting, str):
        raise ConfigError(
            f"velocity_reversion_s: expected a time constant [s], 'demos' or None, got {setting!r}"
        )
    return setting


@dataclass(frozen=True)
class TrainedModel:
    """A fitted model of one kind plus the dimension names it observes and controls."""

    kind: ModelKind
    observed: tuple[str, ...]
    """Observed dimension names, in policy-input order (``"joint_pos[0]"``, …)."""
    controls: tuple[str, ...]
    """Control dimension names (``"ref_pose[0]"``, …)."""
    model: EnBIP | ProMP | BCModel
    settings: PolicySettings = field(default_factory=PolicySettings)
    tracking: TrackingModel | None = None
    """The demos' tracking-deviation statistics (EnBIP; None for files written before them)."""
    teleoperated: bool | None = None
    """Whether most training demos were made through the page's inputs
    (``learning.episode.demos_teleoperated``; the episode's feed-forward rule reads it; None for
    files written before it)."""

    @property
    def demo_durations(self) -> np.ndarray | None:
        """Durations of the training demonstrations [s], shape (N,); None for BC."""
        if isinstance(self.model, EnBIP):
            return self.model.durations
        if isinstance(self.model, ProMP):
            return self.model.base.durations
        return None

    def save(self, path: str | Path) -> Path:
        """Write the model (npz + JSON header with kind, observed, controls); returns the path."""
        from learning.modelio import save_model_file

        inner = self.model
        arrays: dict[str, np.ndarray] = {}
        meta: dict[str, object] = {}
        if isinstance(inner, BCModel):
            arrays = {f"coef_{k}": c for k, c in enumerate(inner.coefs)}
            arrays |= {f"intercept_{k}": b for k, b in enumerate(inner.intercepts)}
            arrays |= {"x_mean": inner.x_mean, "x_std": inner.x_std, "y_mean": inner.y_mean,
                       "y_std": inner.y_std}  # fmt: skip
            meta = {"n_layers": len(inner.coefs)}
        else:
            base = inner.base if isinstance(inner, ProMP) else inner
            arrays = {"weights": base.weights, "durations": base.durations, "R": base.R,
                      "offset": base.offset}  # fmt: skip
            if isinstance(inner, ProMP):
                arrays["cov_w"] = inner.cov_w
            if self.tracking is not None:
                arrays |= {"tracking_mu": self.tracking.mu, "tracking_sigma": self.tracking.sigma}
            meta = {
                "dim_names": list(base.dim_names),
                "basis": {"kind": base.spec.kind, "n_basis": base.spec.n_basis,
                          "width": base.spec.width},
                "phase_noise": base.phase_noise,
                "dt": base.dt,
            }  # fmt: skip
        s = self.settings
        meta |= {
            "teleoperated": self.teleoperated,
            "observed": list(self.observed),
            "controls": list(self.controls),
            "settings": {"ensemble_size": s.ensemble_size, "lookahead": s.lookahead,
                         "noise_scale": s.noise_scale, "dtw_every": s.dtw_every,
                         "velocity_range": s.velocity_range,
                         "phase_noise_scale": s.phase_noise_scale,
                         "velocity_reversion_s": s.velocity_reversion_s,
                         "learned_rate": s.learned_rate, "tracking_hold": s.tracking_hold,
                         "reference_lead_s": s.reference_lead_s},
        }  # fmt: skip
        return save_model_file(path, kind=self.kind, meta=meta, arrays=arrays)

    def policy_settings(self, **overrides: SettingValue) -> PolicySettings:
        """The settings this model's policies run with: its own, ``overrides`` replacing fields."""
        return PolicySettings(**{**self.settings.__dict__, **overrides})

    def make_policy(self, *, seed: int = 0, **overrides: SettingValue) -> Policy:
        """A fresh policy of this model; ``overrides`` replace fields of :class:`PolicySettings`."""
        s = self.policy_settings(**overrides)
        m = self.model
        if self.kind == "enbip":
            assert isinstance(m, EnBIP)
            return EnBIPPolicy(
                m, observed=self.observed, controls=self.controls, ensemble_size=s.ensemble_size,
                lookahead=s.lookahead, noise_scale=s.noise_scale, velocity_range=s.velocity_range,
                phase_noise_scale=s.phase_noise_scale,
                velocity_reversion_s=reversion_time_s(s.velocity_reversion_s, m.durations),
                learned_rate=s.learned_rate,
                tracking=self.tracking if s.tracking_hold else None,
                reference_lead_s=s.reference_lead_s, seed=seed,
            )  # fmt: skip
        if self.kind in ("promp", "promp_dtw"):
            assert isinstance(m, ProMP)
            clock = None
            if self.kind == "promp_dtw":
                idx = m.base.index(self.observed)
                Wm = m.base.weights.mean(axis=0)  # (D, B)
                phases = np.linspace(0.0, 1.0, 200)
                ref = m.spec.evaluate(phases) @ Wm[idx].T  # (200, m)
                scale = np.maximum(ref.std(axis=0), np.sqrt(m.base.R[idx])) + 1e-9
                clock = DTWClock(
                    ref, scale=scale, offset=ref.mean(axis=0),
                    mean_duration=float(np.mean(m.base.durations)), every=s.dtw_every,
                )  # fmt: skip
            return ProMPPolicy(
                m, observed=self.observed, controls=self.controls, clock=clock, name=self.kind,
                lookahead=s.lookahead, noise_scale=s.noise_scale, seed=seed,
            )  # fmt: skip
        assert isinstance(m, BCModel)
        return BCPolicy(m)


def observe_keys(observe: Sequence[str]) -> list[str]:
    """Demo keys of the observation groups ("joints", "ft", "bracket"); demo keys pass through."""
    keys: list[str] = []
    for g in observe:
        key = OBSERVE_GROUPS.get(g, g)
        if key not in OBSERVE_GROUPS.values():
            raise ConfigError(
                f"observe: expected groups {sorted(OBSERVE_GROUPS)} or keys "
                f"{sorted(OBSERVE_GROUPS.values())}, got {g!r}"
            )
        if key not in keys:
            keys.append(key)
    if not keys:
        raise ConfigError("observe: expected at least one observation group, got none")
    return keys


Trim = Literal["grasped", "none"]


STILL_M = 5e-4
"""Leading/trailing samples whose reference positions stay within this of the first/last
sample's are cut [m] (see :func:`grasp_span`)."""


def grasp_span(demo: DemoLike, trim: Trim) -> slice:
    """Samples the policy is responsible for (``trim="grasped"``).

    Scripted and recorded demos go on after the insertion (hold, release, retreat); the policy
    stops at phase ≈ 1 and the runner releases, so phase 1 must be where the motion ends: the
    span is cut to the grasped samples, then leading and trailing samples whose reference
    positions stay within ``STILL_M`` of the first/last ones are dropped. A stationary end makes
    the phase unobservable exactly where the release threshold lies (the closed loop stalled at
    φ ≈ 0.9 on the 0.3 s hold of the scripted demos). Demos without ``grasped`` are used whole.
    """
    g = demo.obs.get("grasped") if trim == "grasped" else None
    if g is None:
        return slice(None)
    idx = np.flatnonzero(np.asarray(g, dtype=float).reshape(-1) > 0.5)
    if idx.size < 2:
        raise ShapeError(f"demo: expected at least 2 grasped samples, got {idx.size}")
    a, b = int(idx[0]), int(idx[-1]) + 1
    ref = demo.obs.get("ref_pose")
    if ref is not None:
        P = np.asarray(ref, dtype=float)[a:b].reshape(b - a, -1, 7)[:, :, :3]  # (T, arms, 3)
        moved_end = np.flatnonzero(np.max(np.linalg.norm(P - P[-1], axis=2), axis=1) > STILL_M)
        moved_start = np.flatnonzero(np.max(np.linalg.norm(P - P[0], axis=2), axis=1) > STILL_M)
        if moved_end.size and moved_start.size:
            a2, b2 = a + max(int(moved_start[0]) - 1, 0), a + int(moved_end[-1]) + 2
            if b2 - a2 >= 2:
                a, b = a2, b2
    return slice(a, b)


def _demo_dt(demo: DemoLike, span: slice) -> tuple[float, float]:
    """(sample interval [s], duration [s]) of the ``span`` of a demo from ``obs["time"]``."""
    t = np.asarray(demo.obs.get("time", []), dtype=float).reshape(-1)[span]
    if t.size < 2 or not np.all(np.diff(t) > 0):
        raise ShapeError(f"demo: expected an increasing 'time' column, got {t.size} samples")
    return float(np.median(np.diff(t))), float(t[-1] - t[0])


def train(
    kind: ModelKind,
    demos: Sequence[DemoLike],
    *,
    observe: Sequence[str],
    progress: Callable[[float], None] | None = None,
    seed: int = 0,
    n_basis: int = 10,
    trim: Trim = "grasped",
    settings: PolicySettings | None = None,
) -> TrainedModel:
    """Fit a ``kind`` model on ``sim.dataset.Demo`` objects observing the ``observe`` groups.

    The model dimensions are the observed keys' columns followed by the ``ref_pose`` controls;
    each demo is cut to its grasped span (see :func:`grasp_span`). ``progress`` receives
    fractions in [0, 1].
    """
    if kind not in MODEL_KINDS:
        raise ConfigError(f"model kind: expected one of {MODEL_KINDS}, got {kind!r}")
    if len(demos) < 2:
        raise ShapeError(f"train: expected at least 2 demonstrations, got {len(demos)}")
    report = progress or (lambda _p: None)
    keys = [*observe_keys(observe), CONTROL_KEY]
    Ys, names = [], None
    dts, durs = [], []
    tcps, refs = [], []
    for i, d in enumerate(demos):
        Y, n = demo_matrix(d, keys)
        if names is not None and n != names:
            raise DimensionNameError(f"demo {i}: expected columns {names[:3]}…, got {n[:3]}…")
        names = n
        span = grasp_span(d, trim)
        Ys.append(Y[span])
        if "tcp_pose" in d.obs and CONTROL_KEY in d.obs:
            tcps.append(np.asarray(d.obs["tcp_pose"], dtype=float)[span])
            refs.append(np.asarray(d.obs[CONTROL_KEY], dtype=float)[span])
        dt, dur = _demo_dt(d, span)
        dts.append(dt)
        durs.append(dur)
        report(0.3 * (i + 1) / len(demos))
    assert names is not None
    controls = tuple(n for n in names if n.startswith(CONTROL_KEY + "["))
    observed = tuple(n for n in names if n not in controls)
    dt = float(np.median(dts))
    model: EnBIP | ProMP | BCModel
    if kind == "enbip":
        model = EnBIP.fit(Ys, dim_names=names, n_basis=n_basis, dt=dt, durations=durs)
    elif kind in ("promp", "promp_dtw"):
        model = ProMP.fit(Ys, dim_names=names, n_basis=n_basis, dt=dt, durations=durs)
    else:
        model = BCModel.fit(Ys, dim_names=names, observed=observed, controls=controls, seed=seed)
    tracking = None
    if kind == "enbip" and len(tcps) == len(demos):
        tracking = TrackingModel.fit(tcps, refs)
    report(1.0)
    return TrainedModel(
        kind=kind, observed=observed, controls=controls, model=model,
        settings=settings or PolicySettings(), tracking=tracking,
        teleoperated=demos_teleoperated(demos),
    )  # fmt: skip


def load_model(path: str | Path) -> TrainedModel:
    """Read any model saved by :meth:`TrainedModel.save`; bad files raise ModelFileError."""
    header, arrays = load_model_file(path)
    kind = header.get("kind")
    if kind not in MODEL_KINDS:
        raise ModelFileError(f"{path}: expected a model kind of {MODEL_KINDS}, got {kind!r}")
    for key in ("observed", "controls"):
        if not isinstance(header.get(key), list) or not all(
            isinstance(n, str) for n in header[key]
        ):
            raise ModelFileError(f"{path}: expected header field {key!r} (list of names)")
    raw = header.get("settings", {})
    try:
        if isinstance(raw, dict) and isinstance(raw.get("velocity_range"), list):
            raw = {**raw, "velocity_range": tuple(raw["velocity_range"])}
        settings = PolicySettings(**raw) if isinstance(raw, dict) else None
    except TypeError as exc:
        raise ModelFileError(
            f"{path}: expected valid policy settings, got {raw!r} ({exc})"
        ) from exc
    if settings is None:
        raise ModelFileError(f"{path}: expected a settings object, got {type(raw).__name__}")
    model: EnBIP | ProMP | BCModel
    if kind == "enbip":
        model = EnBIP.from_file_contents(path, header, arrays)
    elif kind in ("promp", "promp_dtw"):
        model = ProMP.from_file_contents(path, header, arrays)
    else:
        model = BCModel.from_file_contents(path, header, arrays)
    observed, controls = tuple(header["observed"]), tuple(header["controls"])
    teleoperated = header.get("teleoperated")
    if teleoperated is not None and not isinstance(teleoperated, bool):
        raise ModelFileError(
            f"{path}: expected teleoperated true, false or null, got {teleoperated!r}"
        )
    tracking = None
    if "tracking_mu" in arrays and "tracking_sigma" in arrays:
        try:
            tracking = TrackingModel(
                mu=arrays["tracking_mu"].astype(float), sigma=arrays["tracking_sigma"].astype(float)
            )
        except LearningError as exc:
            raise ModelFileError(f"{path}: expected valid tracking statistics ({exc})") from exc
    if not isinstance(model, BCModel):
        try:
            model.base.index(observed) if isinstance(model, ProMP) else model.index(observed)
        except DimensionNameError as exc:
            raise ModelFileError(f"{path}: observed names do not match the model ({exc})") from exc
    return TrainedModel(
        kind=kind, observed=observed, controls=controls, model=model, settings=settings,
        tracking=tracking, teleoperated=teleoperated,
    )  # fmt: skip
