"""The per-condition oracle distilled (contextual policy search): an agent that probes, then holds.

For the first ``probe_steps`` control steps of an episode it acts as the analytic controller (the
zero action) and watches what a robot senses: the F/T reading, the tracking errors, the relative
twist and the joint velocities. At ``probe_steps`` it turns that window into a few features
(:data:`FEATURES`) and a model maps them to one action, held for the rest of the episode: a gain
schedule chosen per episode, as the per-condition oracle chooses one per condition, but from what
the first moments show rather than from the condition itself. The model is
:class:`LinearGainModel` (ridge regression on standardised features, its output kept within the
range of the actions it was fitted to) or :class:`NeighbourGainModel` (the candidate action with
the lowest mean cost on the nearest training conditions); :mod:`dualarm_gym.experiments.distill`
makes both from oracles searched on the training conditions. A file of it is a JSON like a
constant residual's, with a ``"contextual"`` object in place of ``"constant_action"``
(:func:`dualarm_gym.agents.constant.load_constant` reads both).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from dualarm_gym.errors import DualArmError, InvalidObservation
from dualarm_gym.layout import ObservationLayout

# the entries before the joint columns, whose places do not depend on the arms' size
_SLICES = ObservationLayout(0).slices
_FLOOR = 1e-6  # the floor under the logarithm of a spread or a mean magnitude


def _force_error(w: np.ndarray) -> np.ndarray:
    return w[:, _SLICES["wrench"]][:, 1] - w[:, _SLICES["desired_force"]][:, 0]


def _joint_vel(w: np.ndarray) -> np.ndarray:
    n = (w.shape[1] - ObservationLayout(0).size) // 2  # the columns: joint positions, then velocities
    return w[:, w.shape[1] - n :]


def _log(x: float) -> float:
    return math.log(max(float(x), _FLOOR))


# name -> (what it measures, function of the probe window: (steps, obs_dim) -> float)
FEATURES: dict[str, tuple[str, Callable[[np.ndarray], float]]] = {
    "force_error_mean": (
        "mean of the F/T reading along y_R minus the desired force [N]",
        lambda w: float(np.mean(_force_error(w))),
    ),
    "log_force_error_std": (
        "log of the spread of that force error [log N]: oscillation and noise",
        lambda w: _log(np.std(_force_error(w))),
    ),
    "log_force_rate_std": (
        "log of the spread of its step-to-step change [log N]: fast oscillation",
        lambda w: _log(np.std(np.diff(_force_error(w)))),
    ),
    "log_err_x": (
        "log of the mean |x| tracking error [log m]",
        lambda w: _log(np.mean(np.abs(w[:, _SLICES["rel_pos_error"]][:, 0]))),
    ),
    "log_err_z": (
        "log of the mean |z| tracking error [log m]",
        lambda w: _log(np.mean(np.abs(w[:, _SLICES["rel_pos_error"]][:, 2]))),
    ),
    "log_rot_err": (
        "log of the mean relative orientation error's norm [log rad]",
        lambda w: _log(np.mean(np.linalg.norm(w[:, _SLICES["rel_rot_error"]], axis=1))),
    ),
    "log_err_y": (
        "log of the mean |y| position error, along the force axis [log m]: the approach",
        lambda w: _log(np.mean(np.abs(w[:, _SLICES["rel_pos_error"]][:, 1]))),
    ),
    "log_twist_y_std": (
        "log of the spread of the relative velocity along y_R [log m/s]",
        lambda w: _log(np.std(w[:, _SLICES["rel_twist"]][:, 1])),
    ),
    "log_twist_linear": (
        "log of the mean norm of the relative linear velocity [log m/s]",
        lambda w: _log(np.mean(np.linalg.norm(w[:, _SLICES["rel_twist"]][:, :3], axis=1))),
    ),
    "log_twist_angular": (
        "log of the mean norm of the relative angular velocity [log rad/s]",
        lambda w: _log(np.mean(np.linalg.norm(w[:, _SLICES["rel_twist"]][:, 3:], axis=1))),
    ),
    "log_joint_speed": (
        "log of the mean norm of the joint velocities [log rad/s]: how the arms move, damped or not",
        lambda w: _log(np.mean(np.linalg.norm(_joint_vel(w), axis=1))),
    ),
}


def probe_features(window: np.ndarray, names: Sequence[str] = tuple(FEATURES)) -> np.ndarray:
    """The features ``names`` of a probe window (observations, one row per step)."""
    window = np.asarray(window, dtype=float)
    if window.ndim != 2 or window.shape[0] < 3:
        raise DualArmError(f"a probe window needs at least 3 observations as rows, got shape {window.shape}")
    unknown = [n for n in names if n not in FEATURES]
    if unknown:
        raise DualArmError(f"unknown features {unknown}; valid choices: {list(FEATURES)}")
    return np.array([FEATURES[n][1](window) for n in names])


@dataclass(frozen=True)
class LinearGainModel:
    """``action = clip(bias + W · (f - mean) / scale, low, high)``: features to a held action.

    Attributes:
        features: the names of its inputs, in order (:data:`FEATURES`).
        mean, scale: the standardisation of each feature (the training features' mean and spread).
        weights: (n_features, action_dim); bias: (action_dim,).
        low, high: (action_dim,) bounds on the output, inside [-1, 1] (the fitted actions' range).
    """

    features: tuple[str, ...]
    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray
    bias: np.ndarray
    low: np.ndarray
    high: np.ndarray

    def __post_init__(self):
        n, dim = len(self.features), len(self.bias)
        shapes = {"mean": (n,), "scale": (n,), "weights": (n, dim), "low": (dim,), "high": (dim,)}
        for name, shape in shapes.items():
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != shape or not np.all(np.isfinite(value)):
                raise DualArmError(
                    f"LinearGainModel: {name} must be finite of shape {shape}, got {value.shape}"
                )
            object.__setattr__(self, name, value)
        object.__setattr__(self, "bias", np.asarray(self.bias, dtype=float))
        if (
            np.any(self.scale <= 0)
            or np.any(self.low > self.high)
            or np.any(np.abs([self.low, self.high]) > 1)
        ):
            raise DualArmError("LinearGainModel: scale must be positive and -1 <= low <= high <= 1")
        probe_features(np.zeros((3, ObservationLayout(1).size)), self.features)

    def __call__(self, features: np.ndarray) -> np.ndarray:
        z = (np.asarray(features, dtype=float) - self.mean) / self.scale
        return np.clip(self.bias + z @ self.weights, self.low, self.high)

    @property
    def action_dim(self) -> int:
        return len(self.bias)

    def to_json(self) -> dict[str, Any]:
        return {
            "kind": "linear",
            "features": list(self.features),
            **{
                k: np.asarray(getattr(self, k)).tolist()
                for k in ("mean", "scale", "weights", "bias", "low", "high")
            },
        }

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> LinearGainModel:
        try:
            return cls(
                tuple(doc["features"]), *(doc[k] for k in ("mean", "scale", "weights", "bias", "low", "high"))
            )
        except (KeyError, TypeError, ValueError) as e:
            raise DualArmError(f"not a linear gain model ({e!r})") from None

    @classmethod
    def constant(cls, action: Sequence[float] | np.ndarray) -> LinearGainModel:
        """The model that gives ``action`` whatever the features (no inputs)."""
        a = np.asarray(action, dtype=float)
        return cls(
            (), np.zeros(0), np.ones(0), np.zeros((0, len(a))), a, np.full(len(a), -1.0), np.full(len(a), 1.0)
        )


@dataclass(frozen=True)
class NeighbourGainModel:
    """The candidate action with the lowest mean cost on the ``neighbours`` training conditions
    whose standardised features lie nearest: a cost model over a shared set of candidate actions,
    not a regression of per-condition optima. The per-condition oracle's gains sit at a cliff (a
    gain that suits one condition best is unstable on a neighbour, docs/heldout.md); a mean cost
    over neighbours sees the cliff, an average of their optima lands on it.

    Attributes:
        features, mean, scale: as :class:`LinearGainModel`'s.
        train_features: (n_train, n_features) the training conditions' probe features.
        costs: (n_train, n_candidates) each candidate's force RMSE on each training condition [N]
            (a diverged episode: :data:`DIVERGED_COST`).
        actions: (n_candidates, action_dim) the candidates, in [-1, 1] (the first: the zero action).
        neighbours: how many nearest training conditions are averaged, 1 to n_train.
        fallback: hold the zero action (the analytic controller) where the probe's features lie
            farther from every training condition than any training condition lies from its
            nearest other one (:attr:`reach`): the model does not extrapolate.
    """

    features: tuple[str, ...]
    mean: np.ndarray
    scale: np.ndarray
    train_features: np.ndarray
    costs: np.ndarray
    actions: np.ndarray
    neighbours: int
    fallback: bool = True

    def __post_init__(self):
        name = "NeighbourGainModel"
        arrays = {
            k: np.asarray(getattr(self, k), dtype=float)
            for k in ("mean", "scale", "train_features", "costs", "actions")
        }
        costs, actions = arrays["costs"], arrays["actions"]
        if costs.ndim != 2 or costs.shape[0] < 1 or actions.ndim != 2 or len(actions) != costs.shape[1]:
            raise DualArmError(
                f"{name}: costs must be (n_train, n_candidates) and actions (n_candidates, dim), "
                f"got {costs.shape} and {actions.shape}"
            )
        n = len(self.features)
        for key, shape in {"mean": (n,), "scale": (n,), "train_features": (costs.shape[0], n)}.items():
            if arrays[key].shape != shape:
                raise DualArmError(f"{name}: {key} must have shape {shape}, got {arrays[key].shape}")
        if not all(np.all(np.isfinite(v)) for v in arrays.values()):
            raise DualArmError(f"{name}: the arrays must be finite")
        if np.any(arrays["scale"] <= 0) or np.any(np.abs(actions) > 1):
            raise DualArmError(f"{name}: scale must be positive and the actions in [-1, 1]")
        if isinstance(self.neighbours, bool) or not isinstance(self.neighbours, int):
            raise DualArmError(f"{name}: neighbours must be an int, got {self.neighbours!r}")
        if not isinstance(self.fallback, bool):
            raise DualArmError(f"{name}: fallback must be true or false, got {self.fallback!r}")
        if not 1 <= self.neighbours <= costs.shape[0]:
            raise DualArmError(f"{name}: neighbours must be in [1, {costs.shape[0]}], got {self.neighbours}")
        for k, v in arrays.items():
            object.__setattr__(self, k, v)
        probe_features(np.zeros((3, ObservationLayout(1).size)), self.features)

    @property
    def action_dim(self) -> int:
        return int(self.actions.shape[1])

    @property
    def reach(self) -> float:
        """The largest distance of a training condition to its nearest other one (standardised
        features); ``inf`` with one training condition."""
        z = (self.train_features - self.mean) / self.scale
        d = np.linalg.norm(z[:, None, :] - z[None, :, :], axis=2)
        np.fill_diagonal(d, np.inf)
        return float(d.min(axis=1).max()) if len(z) > 1 else math.inf

    def choice(self, features: np.ndarray) -> int:
        """The index of the candidate chosen for ``features`` (0, the zero action, beyond the
        training conditions' :attr:`reach` where ``fallback`` is set)."""
        z = (np.asarray(features, dtype=float) - self.mean) / self.scale
        dist = np.linalg.norm((self.train_features - self.mean) / self.scale - z, axis=1)
        if self.fallback and dist.min() > self.reach:
            return 0
        near = np.argsort(dist, kind="stable")[: self.neighbours]
        return int(np.argmin(self.costs[near].mean(axis=0)))  # the first of equals: zero first

    def __call__(self, features: np.ndarray) -> np.ndarray:
        return self.actions[self.choice(features)]

    def to_json(self) -> dict[str, Any]:
        return {
            "kind": "neighbours",
            "features": list(self.features),
            "neighbours": self.neighbours,
            "fallback": self.fallback,
            **{
                k: np.asarray(getattr(self, k)).tolist()
                for k in ("mean", "scale", "train_features", "costs", "actions")
            },
        }

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> NeighbourGainModel:
        try:
            return cls(
                tuple(doc["features"]), doc["mean"], doc["scale"], doc["train_features"], doc["costs"],
                doc["actions"], doc["neighbours"], doc["fallback"],
            )  # fmt: skip
        except (KeyError, TypeError, ValueError) as e:
            raise DualArmError(f"not a neighbour gain model ({e!r})") from None


GainModel = LinearGainModel | NeighbourGainModel
DIVERGED_COST = 1e6  # N: the cost of a candidate whose episode diverged
MODELS = {"linear": LinearGainModel, "neighbours": NeighbourGainModel}


def model_from_json(doc: Any) -> GainModel:
    """A gain model from its JSON (its ``"kind"``: :data:`MODELS`)."""
    kind = doc.get("kind") if isinstance(doc, dict) else None
    if kind not in MODELS:
        raise DualArmError(f"a gain model's 'kind' must be one of {list(MODELS)}, got {kind!r}")
    return MODELS[kind].from_json(doc)


def check_obs_shape(obs, obs_dim: int | None, owner: str, source: str | None) -> np.ndarray:
    """``obs`` as an array of shape ``(obs_dim,)`` or ``(n, obs_dim)`` (any size where ``obs_dim``
    is ``None``), else an error naming ``owner`` and the file it came from."""
    obs = np.asarray(obs)
    if obs.ndim not in (1, 2) or (obs_dim is not None and obs.shape[-1] != obs_dim):
        owner += "" if source is None else f" {source!r}"
        dim = "obs_dim" if obs_dim is None else str(obs_dim)
        raise InvalidObservation(
            f"{owner}: obs must have shape ({dim},) or (n, {dim}), got shape {obs.shape}"
        )
    return obs


class ContextualGainsAgent:
    """Probe with the zero action for ``probe_steps`` steps, then hold ``model(features)``.

    The features are those of the observations of steps ``window_start`` to ``probe_steps - 1``
    (the observation each of those steps acted on). SB3's ``predict``: the episode's record is
    the returned ``state`` (one per row of a batch), started afresh where ``episode_start`` is set.

    Args:
        model: features -> action (:class:`LinearGainModel` or :class:`NeighbourGainModel`).
        probe_steps: the steps of the zero action, at least ``window_start + 3``.
        window_start: the first step of the probe window.
        obs_dim: size of the observations ``predict`` accepts (``None``: any).
        source: the file it was loaded from, named in its errors.
    """

    def __init__(
        self,
        model: GainModel,
        probe_steps: int,
        window_start: int,
        obs_dim: int | None = None,
        source: str | None = None,
    ):
        if not (0 <= window_start and window_start + 3 <= probe_steps):
            raise DualArmError(
                "need 0 <= window_start and window_start + 3 <= probe_steps, "
                f"got {window_start}, {probe_steps}"
            )
        self.model, self.probe_steps, self.window_start = model, int(probe_steps), int(window_start)
        self.obs_dim, self.source = obs_dim, source
        self.action_dim = model.action_dim

    def _new_state(self) -> dict[str, Any]:
        return {"step": 0, "window": [], "action": None}

    def _act(self, obs: np.ndarray, s: dict[str, Any]) -> np.ndarray:
        if s["action"] is not None:
            return s["action"]
        if s["step"] >= self.window_start:
            s["window"].append(np.array(obs, dtype=float))
        s["step"] += 1
        if s["step"] == self.probe_steps:  # the window is complete: choose the held action
            every = dict(zip(FEATURES, probe_features(np.stack(s["window"])), strict=True))
            s["action"] = self.model(np.array([every[f] for f in self.model.features])).astype(np.float32)
            s["features"], s["window"] = list(every.values()), []
        return np.zeros(self.action_dim, dtype=np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        obs = check_obs_shape(obs, self.obs_dim, "distilled oracle", self.source)
        if not np.all(np.isfinite(obs)):
            raise InvalidObservation("distilled oracle: the observation holds NaN or inf")
        rows = obs.reshape(-1, obs.shape[-1])
        states = (
            list(state)
            if isinstance(state, (list, tuple)) and len(state) == len(rows)
            else [None] * len(rows)
        )
        starts = (
            np.zeros(len(rows), bool) if episode_start is None else np.broadcast_to(episode_start, len(rows))
        )
        states = [
            self._new_state() if (s is None or start) else s for s, start in zip(states, starts, strict=True)
        ]
        actions = np.stack([self._act(o, s) for o, s in zip(rows, states, strict=True)])
        return (actions[0], states) if obs.ndim == 1 else (actions, states)

    def __repr__(self) -> str:
        return f"ContextualGainsAgent(probe_steps={self.probe_steps}, features={list(self.model.features)})"
