"""A linear gain schedule: the residual action as an affine function of a few features of what
the robot senses, ``a = clip(b + W φ(obs), -1, 1)``, zero-initialised (``W = 0, b = 0`` is the
analytic controller). It is what the policy search on the score
(:mod:`dualarm_gym.experiments.policy_search`) optimises: few parameters (6 x 8), deterministic,
and cheap enough to act for a whole batch of envs in one matrix product.

The features φ (:data:`FEATURES`), each scaled to about unit size on the task:

* the force error of the F/T reading along ``y_R``, ``(F_des - F) / |F_task|``;
* the desired force's ramp, ``F_des / F_task`` (0 at the start, 1 after the ramp);
* the relative position error along ``x_R`` and ``z_R`` [/ 1 cm];
* the relative speed along ``y_R``, the press direction [/ 5 cm/s];
* the trajectory phase, ``sin ωt`` and ``cos ωt``;
* the episode's fraction.

A *slower* schedule (``hold = k``) decides every ``k`` control cycles and holds its action in
between, as VICES and robosuite run their policies at a few Hz over a faster control loop: at
125 Hz, ``k = 25`` is 5 decisions a second. Its agent keeps the held action in SB3's recurrent
``state`` (pass it back each step, with ``episode_start`` at a reset, as the evaluation does).

The file (``schedule.json``) records the weights, the hold, the env it was made for and its
search, and is an agent for ``agents.load`` and ``dualarm-eval --agent``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from dualarm_gym.agents.observations import check_hold, check_obs, held_actions
from dualarm_gym.errors import DualArmError
from dualarm_gym.layout import MAX_COLUMNS, ObservationLayout

_OBS_SIZES = tuple(ObservationLayout(n).size for n in range(1, MAX_COLUMNS + 1))
SCHEDULE_FORMAT = "dualarm_gym linear gain schedule 1"
FEATURES = ("force_error", "force_ramp", "e_x", "e_z", "v_press", "phase_sin", "phase_cos", "fraction")
N_FEATURES = len(FEATURES)
_SCALE_POS, _SCALE_SPEED = 0.01, 0.05  # [m], [m/s]
# the entries of the dual-arm observation the features read (layout.OBSERVATION's order, the same
# for every pair: the joint entries come last)
_E_X, _E_Z, _V_Y, _F_Y, _F_DES, _SIN, _COS, _FRACTION = 0, 2, 7, 13, 18, 19, 20, 21


_GATHER = np.array([_F_DES, _F_DES, _E_X, _E_Z, _V_Y, _SIN, _COS, _FRACTION])  # φ's entries, before scaling


def features(obs: np.ndarray, task_force: float) -> np.ndarray:
    """φ of observations ``(..., n_obs)``: ``(..., N_FEATURES)``."""
    obs = np.asarray(obs)
    # float64 arithmetic, whatever the observation's type; one gather, one subtraction and one
    # division by each entry's scale (by 1 where there is none, which is exact)
    phi = obs[..., _GATHER].astype(float)
    phi[..., 0] -= obs[..., _F_Y]
    phi /= (max(abs(task_force), 1.0), task_force or 1.0, _SCALE_POS, _SCALE_POS, _SCALE_SPEED, 1, 1, 1)
    if not task_force:
        phi[..., 1] = 0.0
    return phi


def actions(params: np.ndarray, obs: np.ndarray, task_force: float) -> np.ndarray:
    """The actions of one schedule per observation row: ``params`` ``(n, 6, N_FEATURES + 1)``
    (bias last) and ``obs`` ``(n, n_obs)`` give ``(n, 6)`` in [-1, 1]."""
    phi = features(obs, task_force)
    return np.clip(np.einsum("nij,nj->ni", params[..., :-1], phi) + params[..., -1], -1.0, 1.0)


class LinearScheduleAgent:
    """The schedule as an agent with SB3's ``predict`` (deterministic whatever is asked).

    Args:
        params: ``(n_action, N_FEATURES + 1)`` weights, the bias in the last column.
        task_force: the task's desired force [N] (the features' scale).
        env_id, env_kwargs: the env it was made for (what ``dualarm-eval --agent`` runs).
        hold: control cycles each decision is held (1: it decides every cycle). With ``hold > 1``
            the returned ``state`` is ``(held actions, cycles since their decision)``: pass it
            back, and ``episode_start`` True at a reset (a ``state`` of None decides anew).
    """

    def __init__(
        self,
        params,
        task_force: float,
        env_id: str = "",
        env_kwargs: Mapping[str, Any] | None = None,
        hold: int = 1,
    ):
        params = np.asarray(params, dtype=float)
        if params.ndim != 2 or params.shape[1] != N_FEATURES + 1 or not np.all(np.isfinite(params)):
            raise DualArmError(
                f"a linear schedule's params are finite (n_action, {N_FEATURES + 1}) weights, got shape "
                f"{params.shape}"
            )
        self.params, self.task_force, self.hold = params, float(task_force), check_hold(hold, "a schedule")
        self.env_id, self.env_kwargs = env_id, dict(env_kwargs or {})

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        obs = check_obs(obs, _OBS_SIZES, owner="LinearScheduleAgent")
        flat = obs.reshape(-1, obs.shape[-1])
        n, shape = len(flat), (*obs.shape[:-1], self.params.shape[0])
        if self.hold == 1:
            out = actions(np.broadcast_to(self.params, (n, *self.params.shape)), flat, self.task_force)
            return out.reshape(shape).astype(np.float32), state

        def decide(rows: np.ndarray) -> np.ndarray:
            every = np.broadcast_to(self.params, (len(rows), *self.params.shape))
            return actions(every, rows, self.task_force)

        held, state = held_actions(decide, flat, self.hold, self.params.shape[0], state, episode_start)
        return held.reshape(shape), state

    def __repr__(self) -> str:
        held = f", hold {self.hold}" if self.hold > 1 else ""
        return f"LinearScheduleAgent({self.env_id}, |W| = {np.abs(self.params).sum():.3g}{held})"


def write_schedule(path: Path, agent: LinearScheduleAgent, search: dict[str, Any]) -> None:
    """Write ``agent`` and the record of its search to ``path`` (atomically), as a result file that
    :func:`dualarm_gym.agents.constant.load_constant` (and so ``agents.load``) reads."""
    from dualarm_gym.storage import atomic_write_json

    atomic_write_json(
        path,
        {
            "env_id": agent.env_id,
            "env_kwargs": agent.env_kwargs,
            "schedule": {
                "format": SCHEDULE_FORMAT,
                "task_force": agent.task_force,
                "features": list(FEATURES),
                "params": agent.params.tolist(),
                "hold": agent.hold,
            },
            "search": search,
        },
    )


def schedule_agent(where: str, doc: Any, env_id: str, env_kwargs: Mapping[str, Any], action_dim: int):
    """The :class:`LinearScheduleAgent` of a result file's ``"schedule"`` entry ``doc``.

    Raises:
        DualArmError: the entry is not a schedule of these features and this action's size.
    """
    if not isinstance(doc, Mapping) or doc.get("format") != SCHEDULE_FORMAT:
        raise DualArmError(f"{where}: 'schedule' is not a linear gain schedule (format {SCHEDULE_FORMAT!r})")
    if list(doc.get("features", [])) != list(FEATURES):
        raise DualArmError(f"{where} was made on the features {doc.get('features')}, these are {FEATURES}")
    try:
        # a file of before the hold decides every cycle
        agent = LinearScheduleAgent(doc["params"], doc["task_force"], env_id, env_kwargs, doc.get("hold", 1))
    except (KeyError, TypeError, ValueError) as e:
        raise DualArmError(f"{where}: the schedule is damaged: {e!r}") from None
    if agent.params.shape[0] != action_dim:
        n = agent.params.shape[0]
        raise DualArmError(f"{where}: the schedule acts on {n} entries, {env_id}'s action has {action_dim}")
    return agent


def load_schedule(path: str | Path) -> LinearScheduleAgent:
    """The :class:`LinearScheduleAgent` of a result file written by :func:`write_schedule` (the
    evaluation reads it through :func:`dualarm_gym.agents.constant.load_constant`, which also
    checks its action against the env's).

    Raises:
        DualArmError: the file is missing, damaged or not a schedule (the message names it).
    """
    where = repr(str(path))
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise DualArmError(f"cannot read the gain schedule {where}: {e}") from None
    if not isinstance(doc, dict) or "schedule" not in doc:
        raise DualArmError(f"{where} is not a linear gain schedule's result file (no 'schedule')")
    params = doc["schedule"].get("params") if isinstance(doc["schedule"], dict) else None
    n_action = len(params) if isinstance(params, list) else 0
    return schedule_agent(
        where, doc["schedule"], doc.get("env_id", ""), doc.get("env_kwargs") or {}, n_action
    )
