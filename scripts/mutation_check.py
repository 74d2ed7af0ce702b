"""A curated mutation check: deliberate breakages, applied one at a time to a scratch copy of the
repository, each of which the tests named for it must catch.

    .venv/bin/python scripts/mutation_check.py                      # all (about 22 minutes)
    .venv/bin/python scripts/mutation_check.py -k psi -k "resume:"  # names containing either
    .venv/bin/python scripts/mutation_check.py --snippets-only      # does the list still apply?

Each mutation replaces one exact snippet of one file (it is an error if the snippet is not found
exactly once, so the list cannot silently go stale), then runs its tests on the scratch copy with
its own compiled-step cache: the physics breakages run the behaviour tests (``TESTS``), the others
name the tests of their own layer (evaluation, statistics, held-out verdicts, conditions, results
store, training and resume, agents). A mutation its tests do not catch is a *survivor*; the script
lists them and exits 1 if there are any. It is not part of CI (it takes minutes); its last result
is recorded in docs/testing.md.

The checkout keeps ``agents/``, ``train/`` and ``envs_assets/`` at the top level, and the editable
install maps them into ``dualarm_gym`` with an import finder that points at *this* checkout: in a
scratch copy ``dualarm_gym`` would come from the copy but ``dualarm_gym.agents`` from here, and a
mutation of ``agents/`` would go untested. The copy therefore links them into its own
``dualarm_gym/`` and puts itself first on ``PYTHONPATH`` (so that the test's child processes, the
training and evaluation CLIs, import the copy too), and a preflight refuses to run (exit 2) unless
a child Python, from the copy and from elsewhere, imports every one of them from the copy. (The
links are why no list names tests/test_model.py: a wheel built from the copy would hold them.)
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TESTS = (
    "tests/test_behaviour.py",
    "tests/test_native.py",
    "tests/test_control.py",
    "tests/test_env.py",
    "tests/test_layout.py",
    "tests/test_tasks.py",
    "tests/test_fri.py",
    # J_R is computed once (kinematics.relative_state), so its finite-difference tests hold it
    "tests/test_kinematics.py",
    "tests/test_mobile_kinematics.py",
)
# package folder in a copy of the checkout -> the top-level folder pyproject.toml maps it from
MAPPED = {
    "dualarm_gym/agents": "agents",
    "dualarm_gym/train": "train",
    "dualarm_gym/envs_assets": "envs_assets",
}
# a room of files: a snippet must occur exactly once among them (the one edited)
PY = ("dualarm_gym/controller.py", "dualarm_gym/kinematics.py", "dualarm_gym/robot.py")
C = "dualarm_gym/native/dualarm_step.c"
TASKS = "dualarm_gym/tasks.py"
ENV = ("dualarm_gym/envs/dual_arm_env.py", "dualarm_gym/robot.py")

Edit = tuple[str | tuple[str, ...], str, str]  # (file or room of files, exact snippet, replacement)


@dataclass(frozen=True)
class Mutation:
    """One breakage: its edits, and the tests that must catch it.

    ``tests`` are pytest paths or node ids; ``marker`` is pytest's ``-m`` (``None`` runs every test
    named, slow ones included, for a breakage that only a named slow test can see).
    """

    edits: tuple[Edit, ...]
    tests: tuple[str, ...] = TESTS
    marker: str | None = "not slow"


# name -> the edits that make it, (file, exact snippet, replacement). A behaviour the two backends
# share is broken in both at once, the same way, so that the cross-backend equality tests cannot
# catch it and only a test of the behaviour itself can.
PHYSICS: dict[str, list[Edit]] = {
    "null space not projected": [
        (PY, "tau = jac.T @ wrench_cmd + tau0 - jac.T @ np.linalg.solve(lam_inv, minv_jt @ tau0)",
         "tau = jac.T @ wrench_cmd + tau0"),
        (C, "for (int i = 0; i < 6; i++) wcmd[i] -= lam_y[i];", "(void)lam_y;"),
    ],
    "force error sign": [
        (PY, "f_err = force - wrench[fa]", "f_err = wrench[fa] - force"),
        (C, "double f_err = t_force - c->wrench[fa];", "double f_err = c->wrench[fa] - t_force;"),
    ],
    "psi sign": [
        (PY, "full[:3, rc] -= s @ full[3:, rc]", "full[:3, rc] += s @ full[3:, rc]"),
        (C, "full[col] -= p[1] * w[2] - p[2] * w[1];\n        full[nv + col] -= p[2] * w[0] - p[0] * w[2];\n"
            "        full[2 * nv + col] -= p[0] * w[1] - p[1] * w[0];",
         "full[col] += p[1] * w[2] - p[2] * w[1];\n        full[nv + col] += p[2] * w[0] - p[0] * w[2];\n"
         "        full[2 * nv + col] += p[0] * w[1] - p[1] * w[0];"),
    ],
    "no gravity compensation": [
        (PY, "tau = self.active + data.qfrc_bias[cols.dofs]", "tau = self.active + 0.0"),
        (C, "d->ctrl[c->actuators[i]] = tau[i] + d->qfrc_bias[c->dofs[i]];", "d->ctrl[c->actuators[i]] = tau[i];"),
        (C, "t[i] = tau[i] + d->qfrc_bias[c->dofs[i]];", "t[i] = tau[i];"),
    ],
    "force integral not reset between episodes": [
        (ENV, "        self.controller.reset()\n", ""),
        (C, "  c->integral[0] = 0.0;\n", ""),
    ],
    "damping does not keep the damping ratio": [
        (PY, "kd = g.kd_array * np.sqrt(res.kp) * res.kd", "kd = g.kd_array * res.kp * res.kd"),
        (C, "c->kd[i] * sqrt(sm) * exp2", "c->kd[i] * sm * exp2"),
    ],
    "lever term dropped": [
        (PY, "moment = moment + np.cross(p_sensor - at.site_xpos[tool.ee_site], force)", "moment = moment"),
        (C, "for (int i = 0; i < 3; i++) lever[i] = p_s[i] - p_ee[i];",
         "for (int i = 0; i < 3; i++) lever[i] = 0.0 * (p_s[i] - p_ee[i]);"),
    ],
    "tool weight not compensated": [
        (PY, "force = r_sensor @ reading[:3] + cols.weight", "force = r_sensor @ reading[:3]"),
        (C, "for (int i = 0; i < 3; i++) force_w[i] += c->weight[i];", ""),
    ],
    "rotation error sign": [
        (PY, "return 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])",
         "return -0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])"),
        (C, "  res[0] = 0.5 * (m[7] - m[5]);\n  res[1] = 0.5 * (m[2] - m[6]);\n  res[2] = 0.5 * (m[3] - m[1]);",
         "  res[0] = -0.5 * (m[7] - m[5]);\n  res[1] = -0.5 * (m[2] - m[6]);\n  res[2] = -0.5 * (m[3] - m[1]);"),
    ],
    "null-space damping dropped": [
        (PY, "- g.null_kd_array * (rel.jac_ref @ qvel)", "- 0.0 * (rel.jac_ref @ qvel)"),
        (C, "f_null[i] = c->null_kp[i] * f_null[i] - c->null_kd[i] * v;", "f_null[i] = c->null_kp[i] * f_null[i];"),
    ],
    "no force feedforward": [
        (PY, "(force if g.force_feedforward else 0.0)", "0.0"),
        (C, "(c->force_feedforward[0] ? t_force : 0.0)", "0.0"),
    ],
    "action not clipped": [
        (ENV, "action = np.clip(action, -1.0, 1.0)", "action = action"),
        (C, "action[i] = fmin(fmax(c->action[i], -1.0), 1.0);", "action[i] = c->action[i];"),
    ],
    "action axes swapped (the layout table)": [
        ("dualarm_gym/layout.py", '(("log2_kp", i),), "gain") for i in MOTION_AXES)',
         '(("log2_kp", {3: 4, 4: 3}.get(i, i)),), "gain") for i in MOTION_AXES)'),
    ],
    "no divergence check": [
        (ENV, "np.abs(d.qvel).max() < self.step_spec.max_joint_speed", "True"),
        (C, "if (!(fabs(d->qvel[i]) < c->max_joint_speed[0])) diverged = 1;", "(void)i;"),
    ],
    "force ramp dropped": [
        (TASKS, "ramp = np.minimum(1.0, t / self.force_ramp) if", "ramp = np.ones_like(t) if"),
    ],
    "contact force sign": [
        (TASKS, "                sign = 1.0\n", "                sign = -1.0\n"),
        (C, "      sign = 1.0;\n", "      sign = -1.0;\n"),
    ],
    "motion reward not squared": [
        (TASKS, "min(em * em, 4.0)", "min(abs(em), 4.0)"),
        (C, "fmin(em * em, 4.0)", "fmin(fabs(em), 4.0)"),
    ],
    "sensor noise not added": [
        (ENV, "wrench = wrench + row[0:6] + self.ft_bias", "wrench = wrench + self.ft_bias"),
        (C, "      c->wrench[i] += row[i];\n", ""),
    ],
    "mobile J'_R: tool-base columns not moved to p2": [
        (PY, "full[:3, bc] += s @ full[3:, bc]", "pass"),
        (C, "full[col] += p[1] * w[2] - p[2] * w[1];\n        full[nv + col] += p[2] * w[0] - p[0] * w[2];\n"
            "        full[2 * nv + col] += p[0] * w[1] - p[1] * w[0];", "(void)w;"),
    ],
    "mobile bases not held in the null space": [
        (PY, "tau0[bd] += kp_b * (cols.base_home - data.qpos[cols.base_qpos]) - kd_b * qvel[bd]", "pass"),
        (C, "tau0[dof] += c->base_kp[i] * (c->base_home[i] - d->qpos[c->base_qpos[i]]) - c->base_kd[i] * qvel[dof];",
         "(void)dof;"),
    ],
    "FRI: the command not delayed": [
        (PY, "        if not self.queue:\n            self.active = tau_user.copy()\n            return", "        self.active = tau_user.copy()\n        return"),
        (C, "  if (delay == 0) return; /* applied at once: robot_side reads c->tau */", "  if (delay >= 0) return;"),
    ],
    "FRI: Cartesian damping of the wrong sign": [
        (PY, "tau[places] = tau[places] - self.damping[arm] @ data.qvel[dofs]", "tau[places] = tau[places] + self.damping[arm] @ data.qvel[dofs]"),
        (C, "        t[col] = t[col] - acc;", "        t[col] = t[col] + acc;"),
    ],
    "FRI: the robot's model error ignored": [
        (PY, "            tau = tau + self.bias_error\n", "            pass\n"),
        (C, "    for (int i = 0; i < n; i++) t[i] = t[i] + c->bias_err[i];", "    (void)0;"),
    ],
    "FRI: the F/T filter ignored": [
        (PY, "            self.ft_state = self.ft_state + self.ft_alpha * (raw - self.ft_state)", "            self.ft_state = raw"),
        (C, "    c->ft_state[i] = c->ft_state[i] + a * (sd[c->force_adr[0] + i] - c->ft_state[i]);", "    c->ft_state[i] = sd[c->force_adr[0] + i];"),
        (C, "    c->ft_state[3 + i] = c->ft_state[3 + i] + a * (sd[c->torque_adr[0] + i] - c->ft_state[3 + i]);", "    c->ft_state[3 + i] = sd[c->torque_adr[0] + i];"),
    ],
    # the other action spaces (action_mode): each effect dropped in both backends
    "target shift ignored": [
        (PY, "err = err + res.pose_offset", "err = err"),
        (C, "err[i] = c->t_p_rel[i] + offset[i] - c->p_rel[i];", "err[i] = c->t_p_rel[i] - c->p_rel[i];"),
        (C, "for (int i = 3; i < 6; i++) err[i] += offset[i];", ""),
    ],
    "set-point shift ignored": [
        (PY, "force = target.force + res.force_offset", "force = target.force"),
        (C, "double t_force = c->t_force[0] + eff[EFF_FORCE_OFFSET];", "double t_force = c->t_force[0];"),
    ],
    "damping factor ignored": [
        (PY, "kd = g.kd_array * np.sqrt(res.kp) * res.kd", "kd = g.kd_array * np.sqrt(res.kp)"),
        (C, " * exp2(eff[EFF_LOG2_KD + i])", ""),
    ],
}  # fmt: skip

STATS = "dualarm_gym/evaluation/stats.py"
EVAL = tuple(
    f"dualarm_gym/{m}.py"
    for m in ("evaluation/runner", "evaluation/store", "evaluation/metrics", "evaluation/report",
              "experiments/comparison", "experiments/agents")
)  # fmt: skip
HELDOUT = "dualarm_gym/experiments/heldout.py"
COND = "dualarm_gym/conditions.py"
FILES = "dualarm_gym/storage.py"
TRAINING = "agents/training.py"
RUN_FOLDER = "agents/run_folder.py"
POLICIES = "agents/policies.py"
SWEEP = "agents/sweep.py"
ROBOTS = "dualarm_gym/robots.py"
ROBOT_FIELDS = "dualarm_gym/robot_fields.py"

# the tests of each layer (a catch stops at the first failure, so only a survivor runs them all)
NUMBERS = "tests/test_eval_numbers.py"
T_EVAL = (
    NUMBERS,
    "tests/test_evaluate.py",
    "tests/test_agents.py::test_t_critical_values",
    "tests/test_agents.py::test_mean_ci_and_bootstrap",
)
T_HELDOUT = (NUMBERS, "tests/test_heldout.py")
T_CONDITIONS = (
    "tests/test_conditions.py",
    f"{NUMBERS}::test_every_heldout_row_draws_the_same_heldout_conditions_per_seed",
)
T_STORE = ("tests/test_results_folder.py", "tests/test_results_defects.py", "tests/test_evaluate.py")
T_TRAIN = (
    "tests/test_training_behaviour.py",
    f"{NUMBERS}::test_training_seeds_its_envs_as_documented",
    "tests/test_train.py",
)
T_AGENTS = ("tests/test_agents.py", "tests/test_agent_defects.py")
T_SAFETY = ("tests/test_run_safety.py",)  # run folders held, the registry's and the tare's inputs
# compared with numbers recorded on another CPU: a tolerance of its own, no behaviour's catch
NOT_RECORDED = "not slow and not recorded"


def _layer(tests: tuple[str, ...], *edits: Edit, marker: str | None = "not slow") -> Mutation:
    return Mutation(edits, tests, marker)


def _distilled(*edits: Edit) -> Mutation:  # the distilled oracle's tests, not its shipped files
    return _layer(("tests/test_distill.py",), *edits, marker=NOT_RECORDED)


def _privileged(*edits: Edit) -> Mutation:  # the asymmetric critic's and RMA's tests
    return _layer(("tests/test_asymmetric.py", "tests/test_rma.py"), *edits)


# The layers a user reads the physics through. Each names the tests that must catch it, so that a
# breakage of the evaluation runs the evaluation's tests, not the physics'.
LAYERS: dict[str, Mutation] = {
    # -- statistics (dualarm_gym/stats.py) and the evaluation's numbers (dualarm_gym/evaluate.py)
    "bootstrap: the samples resampled unpaired": _layer(T_EVAL,
        (STATS, "stats = np.array([statistic(*(a[i] for a in arrays)) for i in idx], dtype=float)",
         "stats = np.array([statistic(*(a[rng.integers(0, n, n)] for a in arrays)) for i in idx], dtype=float)")),
    "bootstrap: a 90 % interval for the 95 % one": _layer(T_EVAL,
        (STATS, "np.percentile(stats, [2.5, 97.5])", "np.percentile(stats, [5.0, 95.0])")),
    "t-interval: the spread of the seeds, not of their mean": _layer(T_EVAL,
        (STATS, "* float(x.std(ddof=1)) / math.sqrt(x.size)", "* float(x.std(ddof=1))")),
    "t-interval: the normal quantile for few seeds": _layer(T_EVAL,
        (STATS, "        return _T975[df - 1]\n", "        return _Z975\n")),
    "force RMSE reduction: its sign": _layer(T_EVAL,
        (EVAL, "return 1.0 - np.mean(new) / np.mean(base)", "return np.mean(new) / np.mean(base) - 1.0")),
    "J_R - J'_R rows: the difference's sign": _layer(T_EVAL,
        (EVAL, "diffs = [ea[k] - eb[k] for ea, eb in", "diffs = [eb[k] - ea[k] for ea, eb in")),
    "J_R - J'_R rows: the label": _layer(T_EVAL,
        (EVAL, "Δ force RMSE, J_R − J'_R (N)", "Δ force RMSE, J'_R − J_R (N)")),
    "J_R - J'_R rows: not paired by seed": _layer(T_EVAL,
        (EVAL, 'zip(a["per_seed"], b["per_seed"], strict=True)', 'zip(a["per_seed"], b["per_seed"][::-1], strict=True)')),
    "gap closed: its direction": _layer(T_EVAL,
        (EVAL, "return (np.mean(base_prime) - np.mean(res_prime)) / (np.mean(base_prime) - np.mean(base_jr))",
         "return (np.mean(res_prime) - np.mean(base_prime)) / (np.mean(base_prime) - np.mean(base_jr))")),
    "settle window ignored": _layer(T_EVAL,
        (EVAL, "keep = log[:, 0] > settle_seconds", "keep = log[:, 0] >= 0.0")),
    "settle rule: the sample at the settle time kept": _layer(T_EVAL,
        (EVAL, "keep = log[:, 0] > settle_seconds", "keep = log[:, 0] >= settle_seconds")),
    "J_R table: the mean over seeds leaves one out": _layer(T_EVAL,
        (EVAL, "mean, lo, hi = stats.mean_ci([e[k] for e in eps])", "mean, lo, hi = stats.mean_ci([e[k] for e in eps[1:]])")),
    "agent table: the mean over seeds leaves one out": _layer(T_EVAL,
        (EVAL, "        values = [e[name] for e in episodes]\n", "        values = [e[name] for e in episodes[1:]]\n")),
    "agent target: the position errors ignored": _layer(T_EVAL,
        (EVAL, "bool(red[0] >= TARGET_FORCE_REDUCTION and not worse)", "bool(red[0] >= TARGET_FORCE_REDUCTION)")),
    # -- held-out verdicts (dualarm_gym/heldout.py)
    "held-out target: more contact loss allowed": _layer(T_HELDOUT,
        (HELDOUT, 'if mean > (1e-4 if metric == "out_of_contact" else 0.0):', 'if metric != "out_of_contact" and mean > 0.0:'),
        marker=NOT_RECORDED),
    "held-out target: a larger |e_x| allowed": _layer(T_HELDOUT,
        (HELDOUT, 'if mean > (1e-4 if metric == "out_of_contact" else 0.0):',
         'if metric != "err_x" and mean > (1e-4 if metric == "out_of_contact" else 0.0):'),
        marker=NOT_RECORDED),
    "held-out target: a larger |e_z| allowed": _layer(T_HELDOUT,
        (HELDOUT, 'if mean > (1e-4 if metric == "out_of_contact" else 0.0):',
         'if metric != "err_z" and mean > (1e-4 if metric == "out_of_contact" else 0.0):'),
        marker=NOT_RECORDED),
    "held-out target: divergence allowed": _layer(T_HELDOUT,
        (HELDOUT, "bool(red[0] >= TARGET_REDUCTION and not worse and not diverged)", "bool(red[0] >= TARGET_REDUCTION and not worse)"),
        marker=NOT_RECORDED),
    "best fixed row: the worst taken": _layer(T_HELDOUT,
        (HELDOUT, "best = min(fixed, key=lambda r: means[r])", "best = max(fixed, key=lambda r: means[r])"),
        marker=NOT_RECORDED),
    "best fixed row: the best constant residual left out": _layer(T_HELDOUT,
        (HELDOUT, 'fixed = [r for r in rows if ROWS[r][1] == "fixed"]', 'fixed = [r for r in rows if ROWS[r][1] == "fixed" and "constant" not in r]'),
        marker=NOT_RECORDED),
    "held-out table on the training conditions": _layer(T_HELDOUT,
        (HELDOUT, '    split: str = "heldout",\n    diagnostic: str | None = None,\n    rows: Sequence[str] | None = None,\n    jacobians: Sequence[str] = JACOBIANS,\n) -> dict[str, Any]:',
         '    split: str = "train",\n    diagnostic: str | None = None,\n    rows: Sequence[str] | None = None,\n    jacobians: Sequence[str] = JACOBIANS,\n) -> dict[str, Any]:'),
        marker=NOT_RECORDED),
    # -- conditions (dualarm_gym/conditions.py): the split and the setters
    "split: training draws from the whole range": _layer(T_CONDITIONS,
        (COND, "            v = rng.uniform(h, 1.0 - h, size)\n", "            v = rng.uniform(0.0, 1.0, size)\n")),
    "split: held-out draws reach into the training part": _layer(T_CONDITIONS,
        (COND, "            u = rng.uniform(0.0, 2.0 * h, size)\n", "            u = rng.uniform(0.0, 4.0 * h, size)\n")),
    "split: an integer condition trains on its ends too": _layer(T_CONDITIONS,
        (COND, 'return values[1:-1] if split in ("train", "indist") else [values[0], values[-1]]',
         'return values if split in ("train", "indist") else [values[0], values[-1]]')),
    "condition: the tool mass not set": _layer(T_CONDITIONS,
        (COND, "            model.body_mass[b] = self.mass0 + dm\n", "            model.body_mass[b] = self.mass0\n")),
    "condition: joint friction not scaled": _layer(T_CONDITIONS,
        (COND, 'set_joint_friction(model, self.cols, drawn["friction_scale"], self.damping0)',
         "set_joint_friction(model, self.cols, 1.0, self.damping0)")),
    "condition: the base calibration error's sign": _layer(T_CONDITIONS,
        (COND, "model_kin.body_pos[self.base_body] = self.base_pos0 + r_local @ offset",
         "model_kin.body_pos[self.base_body] = self.base_pos0 - r_local @ offset")),
    "condition: the contact damping ratio not set": _layer(T_CONDITIONS,
        (COND, "return t0 * z0 / (damping * math.sqrt(stiffness)), damping", "return t0 * z0 / (damping * math.sqrt(stiffness)), z0")),
    "condition: the F/T bias moments not scaled by the lever": _layer(T_CONDITIONS,
        (COND, '            drawn["ft_bias"][3:] *= FT_MOMENT_ARM\n', "            pass\n")),
    "condition: the surface tilted about swapped axes": _layer(T_CONDITIONS,
        (COND, "rot = _rotation(tilt[0] * r_2[:, 0] + tilt[1] * r_2[:, 2])", "rot = _rotation(tilt[1] * r_2[:, 0] + tilt[0] * r_2[:, 2])")),
    # -- the results store (dualarm_gym/evaluate.py, dualarm_gym/files.py)
    "episode file: the fingerprint not checked": _layer(T_STORE,
        (EVAL, "and str(found) != key:", "and False:")),
    "episode file: another seed's episode taken": _layer(T_STORE,
        (EVAL, "(seed is not None and found[1] != int(seed))", "False")),
    "episode file: another contender's episode taken": _layer(T_STORE,
        (EVAL, "(contender is not None and found[0] != contender)", "False")),
    "episode file: one that records no seed not told stale": _layer(T_STORE,
        (EVAL, 'if key is not None and not {"seed", "contender"} <= set(z.files):', "if False:")),
    "episode file: its contents not checked": _layer(T_STORE,
        (EVAL, "    problem = _episode_problem(raw)\n", "    problem = None\n")),
    "fingerprint: the episode's settings left out": _layer(T_STORE,
        (EVAL, 'h.update(f"mujoco {mujoco.__version__} backend {backend} {settings}".encode())',
         'h.update(f"mujoco {mujoco.__version__} backend {backend}".encode())')),
    "fingerprint: the agents' code left out": _layer(T_STORE,
        (EVAL, ', *Path(agents.__file__).parent.glob("*.py")}', "}")),
    "atomic writes: written in place": _layer(T_STORE,
        (FILES, "fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)",
         "fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)"),
        (FILES, "        os.replace(tmp, path)\n", "        pass\n")),
    "results folder: files no evaluation wrote overwritten": _layer(T_STORE,
        (FILES, "    if foreign:\n", "    if False:\n")),
    "results folder: another kind's folder taken": _layer(T_STORE,
        (FILES, 'if doc is not None and doc["kind"] != kind:', "if False:")),
    "results folder: killed writes' temporaries left": _layer(T_STORE,
        (FILES, "                (Path(top) / name).unlink(missing_ok=True)\n", "                pass\n")),
    # -- training and resume (agents/training.py, agents/run_folder.py)
    "resume: a fresh normaliser instead of the checkpoint's": _layer(T_TRAIN,
        (TRAINING, "        vec_normalize.set_venv(raw)\n",
         "        vec_normalize = VecNormalize(raw, norm_obs=config.ppo.norm_obs, norm_reward=config.ppo.norm_reward,"
         " clip_obs=config.ppo.clip_obs, gamma=config.ppo.gamma)\n")),
    "resume: the normaliser's statistics frozen": _layer(T_TRAIN,
        (TRAINING, "        vec_normalize.training = True\n", "        vec_normalize.training = False\n")),
    "resume: the episodes on the run's first seeds": _layer(T_TRAIN,
        (TRAINING, "vec_normalize.seed(config.seed + RESUME_SEED_OFFSET + int(model.num_timesteps))", "vec_normalize.seed(config.seed)")),
    "seeding: PPO not seeded": _layer(T_TRAIN,
        (TRAINING, '        seed=config.seed,\n        device="cpu",\n', '        seed=None,\n        device="cpu",\n')),
    "seeding: the evaluation env on the training seeds": _layer(T_TRAIN,
        (TRAINING, "eval_env.seed(config.seed + EVAL_ENV_SEED_OFFSET)", "eval_env.seed(config.seed)")),
    "seeding: one torch thread only from learn on": _layer(T_TRAIN,
        (TRAINING, "    torch.set_num_threads(1)\n    config = usable_threads(config)\n", "    config = usable_threads(config)\n")),
    "checkpoint: resume from the oldest": _layer(T_TRAIN,
        (RUN_FOLDER, "    return found[-1]\n", "    return found[0]\n")),
    "checkpoint: none saved at the end of a session": _layer(T_TRAIN,
        (TRAINING, "            save_checkpoint(run_dir, config, model, config.ppo.keep_checkpoints)\n", "            pass\n")),
    # -- agents loading (agents/policies.py; the evaluation's cache of them)
    "policy: observations not normalised": _layer(T_AGENTS,
        (POLICIES, "return self.model.predict(self.normalize_obs(obs), state, episode_start, deterministic)",
         "return self.model.predict(obs, state, episode_start, deterministic)")),
    "policy: stochastic actions": _layer(T_AGENTS,
        (POLICIES, "return self.model.predict(self.normalize_obs(obs), state, episode_start, deterministic)",
         "return self.model.predict(self.normalize_obs(obs), state, episode_start, False)")),
    "load: the model's spaces not checked": _layer(T_AGENTS,
        (POLICIES, "        if found != expected:\n", "        if False:\n")),
    "load: the normaliser's shape not checked": _layer(T_AGENTS,
        (POLICIES, "        if found != obs_shape:\n", "        if False:\n")),
    "load: the env kwargs it was trained with dropped": _layer(T_AGENTS,
        (POLICIES, "agent = ResidualPPOAgent(model, vec_normalize, env_id, env_kwargs, meta, path=str(path))",
         "agent = ResidualPPOAgent(model, vec_normalize, env_id, {}, meta, path=str(path))")),
    "evaluation: a retrained policy not loaded anew": _layer(T_AGENTS,
        (EVAL, "    return _load_agent_of(path, digest.hexdigest())\n", '    return _load_agent_of(path, "")\n')),
    # -- the step's description, the tasks as data, the force laws, the privileged reward
    "step spec: a gain not given to the compiled step": _layer(("tests/test_step_spec.py",),
        ("dualarm_gym/step_spec.py", '            "kf": g.kf,\n', "")),
    "tasks: the hold trajectory runs eq. (15)": _layer(("tests/test_task_registry.py",),
        ("dualarm_gym/trajectories.py", '{"eq15": _eq15, "hold": _hold, "spiral": _spiral}',
         '{"eq15": _eq15, "hold": _eq15, "spiral": _spiral}')),
    "tasks: the compiled step reads the target table's first row only": _layer(
        ("tests/test_tasks_as_data.py",),
        (C, "(size_t)DAG_NTARGET * (step < last ? step : last);", "(size_t)DAG_NTARGET * 0;")),
    "tasks: the compiled step's success box not checked": _layer(("tests/test_tasks_as_data.py",),
        (C, "  if (c->success_site[0] < 0) return 0.0;", "  return 0.0;")),
    "tasks: the numpy step's success box off by the frame's rotation": _layer(("tests/test_tasks_as_data.py",),
        (TASKS, "local = data.site_xmat[frame].reshape(3, 3).T @", "local = np.eye(3) @")),
    "tasks: a hook the compiled step ignores let through": _layer(("tests/test_tasks_as_data.py",),
        ("dualarm_gym/envs/dual_arm_env.py", "        if refusal is not None:\n", "        if False:\n")),
    "insertion: no fixed rows on the tared FRI robot": _layer(("tests/test_insertion.py",),
        ("dualarm_gym/experiments/insertion.py", 'ROBOTS = ("ideal", "fri", "fri_tare")', 'ROBOTS = ("ideal", "fri")')),
    "insertion: the time ratio over seeds where one failed": _layer(("tests/test_insertion.py",),
        ("dualarm_gym/experiments/insertion.py", 'if x["success"] == 1.0 and y["success"] == 1.0]',
         'if x["success"] == 1.0 or y["success"] == 1.0]')),
    "insertion: the held part's pose error not applied": _layer(("tests/test_insertion.py",),
        ("dualarm_gym/conditions.py", "model.eq_data[self.hold, 3:6] = data0[3:6] + rel @ np.array([dx, 0.0, dz])",
         "model.eq_data[self.hold, 3:6] = data0[3:6]")),
    "insertion: the clearance leaves the peg's bounding volume at the scene's radius": _layer(
        ("tests/test_insertion.py",),
        ("dualarm_gym/conditions.py", "model.bvh_aabb[self.round_bvh, 3:] = np.abs(r_g) @ np.asarray(half)", "pass")),
    "insertion: the clearance leaves the peg's box at the scene's radius": _layer(("tests/test_insertion.py",),
        ("dualarm_gym/conditions.py", "        model.geom_aabb[g, 3:] = half\n", "")),
    "insertion: the clearance gives a capsule a cylinder's bounds": _layer(("tests/test_insertion.py",),
        ("dualarm_gym/conditions.py", "else r + h if kind == _G.mjGEOM_CAPSULE else h", "else h")),
    "insertion: the clearance gives a sphere a cylinder's bounds": _layer(("tests/test_insertion.py",),
        ("dualarm_gym/conditions.py", "top = r if kind == _G.mjGEOM_SPHERE", "top = h if kind == _G.mjGEOM_SPHERE")),
    "insertion: the clearance added to the radius": _layer(("tests/test_insertion.py",),
        ("dualarm_gym/conditions.py", "r = r0 + self.clearance0 - clearance", "r = r0 - self.clearance0 + clearance")),
    "insertion: a held part placed at its hand's pose, its relpose ignored": _layer(("tests/test_insertion.py",),
        ("dualarm_gym/model.py", "data.xpos[b1] + data.xmat[b1].reshape(3, 3) @ model.eq_data[eq, 3:6]",
         "data.xpos[b1] + 0.0 * model.eq_data[eq, 3:6]")),
    "insertion: the spiral presses at the task's full force": _layer(("tests/test_insertion.py",),
        ("dualarm_gym/trajectories.py", 'params["force_scale"], 1.0)', "1.0, 1.0)")),
    "insertion: the peak force read from the pulling side": _layer(("tests/test_insertion.py",),
        ("dualarm_gym/evaluation/metrics.py", '"peak_force": float(max(0.0, -contact.min()))',
         '"peak_force": float(max(0.0, contact.max()))')),
    "insertion: an episode's success not recorded": _layer(("tests/test_insertion.py",),
        ("dualarm_gym/evaluation/runner.py", 'success=bool(info.get("is_success", False)),', "success=False,")),
    "stats: Wilson's interval without its centre shift": _layer(("tests/test_insertion.py",),
        ("dualarm_gym/evaluation/stats.py", "centre = (p + z * z / (2 * n)) / (1 + z * z / n)", "centre = p")),
    "vector env: SAME_STEP returns the terminations after the autoreset cleared them": _layer(
        ("tests/test_tasks_as_data.py",),
        ("dualarm_gym/envs/vector.py", "return self._obs.copy(), self._rewards.copy(), terminations, truncations, infos",
         "return self._obs.copy(), self._rewards.copy(), self._terminations.copy(), truncations, infos")),
    "adaptive impedance: the adaptation's sign (both backends)": _layer(
        ("tests/test_force_adaptation.py", "tests/test_force_laws.py"),
        ("dualarm_gym/force_adaptation.py", "self.phi += g.rate * rate_factor * self.dt * err",
         "self.phi -= g.rate * rate_factor * self.dt * err"),
        (C, "c->aim_phi[0] += c->aim_rate[0]", "c->aim_phi[0] -= c->aim_rate[0]")),
    "adaptive impedance: the measured force not compensated (both backends)": _layer(
        ("tests/test_force_adaptation.py", "tests/test_force_laws.py"),
        ("dualarm_gym/force_adaptation.py", "force = f_meas + (1.0 + g.force_gain * force_factor) * err",
         "force = f_des + g.force_gain * force_factor * err * 0.0"),
        (C, "*force = f_meas + (1.0 + c->aim_force_gain[0] * force_factor) * err;",
         "*force = f_des + c->aim_force_gain[0] * force_factor * err * 0.0;")),
    "privileged reward: the reading scored (both backends)": _layer(("tests/test_privileged.py",),
        ("dualarm_gym/envs/dual_arm_env.py", 'scored = contact_normal if self.config.reward_force == "contact" else normal',
         "scored = normal"),
        (C, "(c->reward_contact[0] ? normal : c->wrench[fa])", "(c->wrench[fa])")),
    "history: a new episode's window keeps the last one's observations": _layer(("tests/test_history.py",),
        ("agents/policies.py", "history, _ = state.update(batch, starts, infos)",
         "history, _ = state.update(batch, np.zeros(n, bool), infos)")),
    "held-out: the oracle's room against the wrong row": _layer(T_HELDOUT,
        ("dualarm_gym/experiments/heldout.py", "                    _series(base, \"force_rmse\"),\n                    _series(rows[oracle],",
         "                    _series(rows[oracle], \"force_rmse\"),\n                    _series(base,")),
    # -- the distilled oracle (probe, then hold)
    "distilled: the window taken from the first step": _distilled(
        ("agents/contextual.py", '        if s["step"] >= self.window_start:\n', "        if True:\n")),
    "distilled: an episode start keeps the last episode's record": _distilled(
        ("agents/contextual.py", "self._new_state() if (s is None or start) else s", "self._new_state() if s is None else s")),
    "distilled: the held action re-chosen from zero features": _distilled(
        ("agents/contextual.py", "s[\"action\"] = self.model(np.array([every[f] for f in self.model.features]))",
         "s[\"action\"] = self.model(0.0 * np.array([every[f] for f in self.model.features]))")),
    "distilled: the fit's intercept penalised": _distilled(
        ("dualarm_gym/experiments/distill.py", "    bias = a.mean(axis=0)\n", "    bias = 0.0 * a.mean(axis=0)\n")),
    "distilled: the neighbours' most costly candidate taken": _distilled(
        ("agents/contextual.py", "return int(np.argmin(self.costs[near].mean(axis=0)))",
         "return int(np.argmax(self.costs[near].mean(axis=0)))")),
    "distilled: a candidate's cost measured on the wrong seed": _distilled(
        ("dualarm_gym/experiments/distill.py", "score, n = agent_score(agent, env, int(key))",
         "score, n = agent_score(agent, env, int(key) + 1)")),
    "distilled: the zero action not a candidate": _distilled(
        ("dualarm_gym/experiments/distill.py", "            best_cost, best_rmse, steps = cost(np.zeros(dim), int(seed))\n",
         "            best_cost, best_rmse, steps = math.inf, math.inf, 0\n")),
    # -- privileged training: the asymmetric critic and RMA
    "asymmetric: the actor reads a condition": _privileged(
        ("agents/privileged.py", "        return self.policy_net(features[..., : self.n_observed])",
         "        return self.policy_net(features[..., : self.n_observed] + features[..., -1:])")),
    "asymmetric: an episode keeps the last episode's conditions": _privileged(
        ("agents/privileged.py", "                )\n            self._read(i)\n", "                )\n")),
    "asymmetric: a log condition placed linearly": _privileged(
        ("dualarm_gym/conditions.py", "        if self.scale == \"log\":\n            return np.log(x / lo) / math.log(hi / lo)\n", "")),
    "rma: the student forgets nothing at an episode start": _privileged(
        ("agents/adaptation.py", "            state.window[fresh] = 0.0\n", "")),
    "rma: the window without the previous action": _privileged(
        ("agents/adaptation.py", "        state.window[:, -1, self.n_obs :] = state.last_action\n", "")),
    "rma: the student acts on the teacher's z at evaluation": _privileged(
        ("agents/adaptation.py", "        action = self.act(normalized, self.estimate_z(state))",
         "        action = self.act(normalized, self.true_z(normalized))")),
    "rma: a resumed fit starts from a fresh module": _privileged(
        ("agents/adaptation.py", "                module.load_state_dict(torch.load(out_dir / MODULE_FILE, weights_only=True)[\"state_dict\"])\n",
         "                pass\n")),
    # -- the dual-arm description (dualarm_gym/description.py)
    "description: joints in any order": _layer(("tests/test_description.py",),
        ("dualarm_gym/description.py", "if last >= 0 and (body == last and k > 0 or not _below(model, body, last)):",
         "if False:")),
    "description: an actuator on another joint passes": _layer(("tests/test_description.py",),
        ("dualarm_gym/description.py", " or model.actuator_trnid[a, 0] != j:", ":")),
    # -- the other arms (docs/robots.md): the compiled step's per-arm sizes, the start poses, the
    # description a copied env keeps, the reference side's columns
    "robots: the compiled damping matrix strides 7 joints on any arm": _layer(("tests/test_robot_envs.py",),
        ("dualarm_gym/native/dualarm_step.c", "jac[(3 * blk + row) * na + j] = acc;",
         "jac[(3 * blk + row) * DAG_MAXARM + j] = acc;")),
    "robots: the start poses of the two arms swapped": _layer(("tests/test_robot_envs.py",),
        ("dualarm_gym/robots.py", "q_reference=tuple(q[task.reference]), q_tool=tuple(q[task.tool])",
         "q_reference=tuple(q[task.tool]), q_tool=tuple(q[task.reference])")),
    "robots: a copied env forgets the model's description": _layer(("tests/test_robot_envs.py",),
        ("dualarm_gym/envs/copies.py", "        description.register(self.model, self._description)\n",
         "        pass\n")),
    "robots: the reference side's columns are half of them (7 + 6)": _layer(("tests/test_robot_envs.py",),
        ("dualarm_gym/model.py", "        n_ref = len(ref.dof_adr) + (3 if self.mobile else 0)\n",
         "        n_ref = self.n // 2\n")),
    # -- no job deletes what another holds; a full disk; the best of a resumed run (issue 31)
    "run lock: a sweep's trial cleans a live run's folder without its lock": _layer(T_SAFETY,
        (SWEEP, "    with run_folder.holding_run(run_dir):\n        run_folder.mark_crashed_sessions(run_dir)\n"
         "        status = _status(run_dir, config.total_timesteps)\n"
         "        if status == \"partial\":  # killed before its first checkpoint: nothing to resume from\n"
         "            run_folder.clear_partial_run(run_dir)\n",
         "    if True:\n        status = _status(run_dir, config.total_timesteps)\n"
         "        if status == \"partial\":\n            shutil.rmtree(run_dir)\n")),
    "run lock: a plain train into a live run told to --resume, a crash not marked": _layer(T_SAFETY,
        (RUN_FOLDER, "    with holding_run(run_dir):\n        crashed = mark_crashed_sessions(run_dir)\n",
         "    crashed: list[int] = []\n")),
    "run lock: a crashed session left 'running'": _layer(T_SAFETY,
        (RUN_FOLDER, '                s.update(status="crashed", crash_seen=seen)\n', "                pass\n")),
    "sweep: a second sweep on a root in use runs": _layer(T_SAFETY,
        (SWEEP, '    with folder_lock(root, SWEEP_LOCK_FILE, "sweep"):\n', "    if True:\n")),
    "training: a full disk's OSError unnamed": _layer(T_SAFETY,
        (RUN_FOLDER, "        if e.errno not in _WRITE_ERRNOS and not inside:\n", "        if True:\n")),
    "training: a failed session left 'running'": _layer(T_SAFETY,
        (TRAINING, "        _record_failure(run_dir, config, entry, int(model.num_timesteps), e)\n", "        pass\n")),
    "resume: the best score forgotten (best/ replaced by a worse model)": _layer(T_SAFETY,
        (TRAINING, "        evaluation.best_mean_reward = _best_so_far(best_meta)\n", "        pass\n")),
    # -- the smaller ones of issue 31: the robot registry, make_vec, dualarm-info, the F/T tare
    "robots: scenes=None a raw AttributeError": _layer(T_SAFETY,
        (ROBOTS, "        if not isinstance(self.scenes, Mapping):\n", "        if False:\n")),
    "robots: a start pose kept as the caller's array": _layer(T_SAFETY,
        (ROBOT_FIELDS, "    return tuple(float(x) for x in q)\n", "    return q\n")),
    "robots: a relative scene path resolved at each gym.make": _layer(T_SAFETY,
        (ROBOT_FIELDS, 'return os.path.abspath(os.path.expanduser(file)) if file.endswith(".xml") else file', "return file")),
    "robots: a registered robot's poses writable": _layer(T_SAFETY,
        (ROBOT_FIELDS, '        out[task] = ReadOnly(frozen, f"robot {robot!r}: start_poses[{task!r}]")\n',
         "        out[task] = frozen\n")),
    "robots: a start inside the surface registered": _layer(T_SAFETY,
        (ROBOTS, "        if not problems:\n            problems += _start_contact(model, task, poses)\n", "")),
    "robots: solve_start_pose takes a reflection for a rotation": _layer(T_SAFETY,
        (ROBOTS, "    if off > ROTATION_TOLERANCE or abs(det - 1.0) > ROTATION_TOLERANCE:\n",
         "    if off > ROTATION_TOLERANCE:\n")),
    "vector: a numpy integer num_envs refused": _layer(T_SAFETY,
        ("dualarm_gym/envs/vector.py", "            or not isinstance(num_envs, (int, np.integer))\n",
         "            or not isinstance(num_envs, int)\n")),
    "info: a pair in a scene it cannot stand in, a traceback": _layer(T_SAFETY,
        ("dualarm_gym/cli/info.py", "    except DualArmError as e:  # a pair that cannot stand in that scene, say\n",
         "    except KeyError as e:\n")),
    "tare: a tare that starts in contact runs": _layer(T_SAFETY,
        ("dualarm_gym/robot.py", "                self._check_tare_start(data)\n", "                pass\n")),
    # -- results keyed by what made them (#31): rows by content, every model file and agent file in
    # the fingerprint, summaries of their own settings, refusals up front (tests/test_result_keys.py)
    "result keys: two agents of one folder name share a label": _layer(("tests/test_result_keys.py",),
        ("dualarm_gym/experiments/agents.py", "    shown = _distinct_names([p for p, _ in snaps.values()])",
         "    shown = [p.name for p, _ in snaps.values()]")),
    "result keys: every agent compared on the last agent's episodes": _layer(("tests/test_result_keys.py",),
        ("dualarm_gym/experiments/agents.py", "        return [e[metric] for e in episodes[name]]",
         "        return [e[metric] for e in episodes[name if name in baselines.values() else group[-1].name]]")),
    "result keys: one agent given twice is two rows": _layer(("tests/test_result_keys.py",),
        ("dualarm_gym/experiments/agents.py", "        snaps[snap.sha256] = (Path(path), snap)\n",
         "        snaps[str(len(snaps))] = (Path(path), snap)\n")),
    "result keys: the arm models under envs_assets/robots left out": _layer(("tests/test_result_keys.py",),
        ("dualarm_gym/evaluation/store.py",
         '    files |= {f for f in assets.rglob("*") if f.is_file() and "__pycache__" not in f.parts}',
         '    files |= set(assets.glob("*.xml"))')),
    "result keys: a user's scene files left out": _layer(("tests/test_result_keys.py",),
        ("dualarm_gym/evaluation/runner.py", '    if scene:\n        text += f" scene {scene}"\n', "")),
    "result keys: a scene's included files not followed": _layer(("tests/test_result_keys.py",),
        ("dualarm_gym/evaluation/store.py", "                            visit(candidate)\n",
         "                            pass\n")),
    "result keys: the agent's fingerprint of its file names": _layer(("tests/test_result_keys.py",),
        ("agents/agent_files.py", '            h.update(f"{role}\\0{len(data)}\\0".encode())\n            h.update(data)\n',
         "            h.update(role.encode())\n")),
    "result keys: an agent read again for each episode": _layer(("tests/test_result_keys.py",),
        ("dualarm_gym/evaluation/runner.py", "            else load_agent(with_agent_read(c).agent or c.agent_path)",
         "            else load_agent(c.agent_path)")),
    "result keys: the summaries of other settings kept": _layer(("tests/test_result_keys.py",),
        ("dualarm_gym/evaluation/store.py", "            (out_dir / name).unlink(missing_ok=True)\n",
         "            pass\n")),
    "result keys: the agents loaded only at their episodes": _layer(("tests/test_result_keys.py",),
        ("dualarm_gym/experiments/agents.py",
         "        check_contenders(contenders, seeds)  # every agent loads, before the folder is touched\n", ""),
        ("dualarm_gym/evaluation/runner.py", "    check_contenders(contenders, seeds)\n", "")),
    "result keys: a truncated adaptation module unnamed": _layer(("tests/test_result_keys.py",),
        ("agents/adaptation.py", "    except Exception as e:  # a truncated archive: EOFError, RuntimeError, pickle's errors\n",
         "    except ImportError as e:\n")),
    "result keys: a policy acts on another robot's env": _layer(("tests/test_result_keys.py",),
        ("agents/policies.py", "    if trained is not None and running != trained:", "    if False:")),
    "result keys: a value repeated in an option accepted": _layer(("tests/test_result_keys.py",),
        ("dualarm_gym/experiments/comparison.py", "            if v in seen:\n", "            if False:\n")),
    "result keys: a seed beyond what an episode file records accepted": _layer(("tests/test_result_keys.py",),
        ("dualarm_gym/cli/evaluate.py", "        if seed_start + n_seeds - 1 > MAX_SEED:", "        if False:")),
    "result keys: held-out seeds the oracle lacks found after the episodes began": _layer(
        ("tests/test_result_keys.py",),
        ("dualarm_gym/cli/evaluate.py", "            if not set(seeds) <= set(heldout.SEEDS):", "            if False:")),
    "result keys: --jacobian and --env-kwargs' jacobian both taken": _layer(("tests/test_result_keys.py",),
        ("train/train.py", "                if given is not None and key in extra and extra[key] != given:",
         "                if False:")),
    "result keys: --robot not passed on to the env": _layer(("tests/test_result_keys.py",),
        ("dualarm_gym/experiments/comparison.py", '            kwargs["robot_model"] = self.robot_model',
         "            pass")),
}  # fmt: skip

# -- the learning issue's pieces: the objective, the splits, the residual set-up, the selection
T_OBJECTIVE = ("tests/test_objective.py",)
T_RESIDUAL = ("tests/test_residual_setup.py", "tests/test_select.py")
LEARNING: dict[str, Mutation] = {
    "objective: the force ramp counted (C)": _layer(T_OBJECTIVE,
        (C, "  out[OUT_REWARD_FORCE] = scored ? -c->reward_weights[W_FORCE]",
         "  out[OUT_REWARD_FORCE] = 1 ? -c->reward_weights[W_FORCE]")),
    "objective: the force ramp counted (numpy)": _layer(T_OBJECTIVE,
        (TASKS, '"reward_force": -weights.force * min(ef * ef, objective.force_cap(self)) if scored else 0.0,',
         '"reward_force": -weights.force * min(ef * ef, objective.force_cap(self)),')),
    "objective: a lost contact never ends the episode (C)": _layer(T_OBJECTIVE,
        (C, "      out[OUT_CONTACT_LOST] = 1.0;\n", "")),
    "objective: the end penalty left out": _layer(T_OBJECTIVE,
        (C, "out[OUT_REWARD_END] = c->end_penalty[0] * (c->max_steps[0] - c->step_count[0]);",
         "out[OUT_REWARD_END] = 0.0;")),
    "objective: the batched env does not terminate a lost contact": _layer(T_OBJECTIVE,
        ("dualarm_gym/envs/vector.py", "        ended = diverged | (self._out[:, _CONTACT_LOST] > 0)",
         "        ended = diverged")),
    "objective: SB3 told to bootstrap a terminated episode": _layer(T_OBJECTIVE,
        ("agents/vec_env.py", 'info["TimeLimit.truncated"] = bool(truncated[i])', 'info["TimeLimit.truncated"] = bool(dones[i])')),
    "splits: the in-distribution split on the training stream": _layer(T_OBJECTIVE,
        (COND, "            rng = np.random.default_rng([INDIST_STREAM, int(rng.integers(2**63))])\n", "")),
    "splits: the in-distribution split on the held-out part": _layer(T_OBJECTIVE,
        (COND, '            split = "train"\n', '            split = "heldout"\n')),
    # (SB3 builds the last layer's bias at zero already: only its weights make the mean nonzero)
    "residual set-up: the last layer's weights not zeroed": _layer(T_RESIDUAL,
        ("agents/residual_setup.py", "            policy.action_net.weight.zero_()\n", "")),
    "residual set-up: no step-0 evaluation": _layer(T_RESIDUAL,
        ("agents/residual_setup.py", "                self._evaluate()\n", "                pass\n")),
    "residual set-up: the burn-in leaves the policy free": _layer(T_RESIDUAL,
        ("agents/residual_setup.py", "                p.requires_grad_(not frozen)", "                p.requires_grad_(True)")),
    "residual set-up: evaluations on fresh episodes": _layer(T_RESIDUAL,
        ("agents/residual_setup.py", "                self.eval_env.seed(VALIDATION_SEED)\n", "                pass\n")),
    "policy search: the batched search decides every cycle whatever the hold": _layer(
        ("tests/test_policy_search.py",),
        ("dualarm_gym/experiments/policy_search.py", "        if t % hold == 0:\n", "        if True:\n")),
    "schedule: a held schedule decides anew every cycle": _layer(("tests/test_policy_search.py",),
        ("agents/observations.py", "    due = age >= hold\n", "    due = age >= 0\n")),
    "schedule: a reset does not decide anew": _layer(("tests/test_policy_search.py",),
        ("agents/observations.py", "np.asarray(episode_start, dtype=bool).reshape(-1), (n,))] = hold",
         "np.asarray(episode_start, dtype=bool).reshape(-1), (n,))] = 0")),
    "action hold: the PPO agent decides anew every cycle": _layer(("tests/test_action_hold.py",),
        ("agents/observations.py", "    due = age >= hold\n", "    due = age >= 0\n")),
    "fallback: fitted without the agent's state": _layer(("tests/test_fallback.py",),
        ("agents/fallback.py", "action, state = agent.predict(obs, state=state, episode_start=start, deterministic=True)",
         "action, _ = agent.predict(obs, episode_start=start, deterministic=True)")),
    "policy search: the zero action not a candidate": _layer(("tests/test_policy_search.py",),
        ("dualarm_gym/experiments/policy_search.py",
         "starts = [np.zeros(dim)] + ([np.asarray(x0)] if np.any(x0) else [])",
         "starts = [np.asarray(x0)] if np.any(x0) else []")),
    "policy search: the start not a candidate": _layer(("tests/test_policy_search.py",),
        ("dualarm_gym/experiments/policy_search.py",
         "starts = [np.zeros(dim)] + ([np.asarray(x0)] if np.any(x0) else [])", "starts = [np.zeros(dim)]")),
    "policy search: the search not started at the start": _layer(("tests/test_policy_search.py",),
        ("dualarm_gym/experiments/policy_search.py", "es = cma.CMAEvolutionStrategy(x0, sigma0,",
         "es = cma.CMAEvolutionStrategy(np.zeros(dim), sigma0,")),
    "policy search: CVaR of the best episodes": _layer(("tests/test_policy_search.py",),
        ("dualarm_gym/experiments/policy_search.py", "np.sort(returns, axis=-1)[..., :worst]",
         "np.sort(returns, axis=-1)[..., -worst:]")),
    "policy search: the generations scored by the mean under --cvar": _layer(("tests/test_policy_search.py",),
        ("dualarm_gym/experiments/policy_search.py", "returns = cvar(batch_returns(venv, params, seeds, hold), alpha)",
         "returns = batch_returns(venv, params, seeds, hold).mean(axis=1)")),
    "heldout: a diverged episode kept in the paired comparison": _layer(("tests/test_heldout.py",),
        ("dualarm_gym/experiments/heldout.py", "keep = np.all(np.isfinite(np.asarray(series, dtype=float)), axis=0)",
         "keep = np.ones(len(series[0]), dtype=bool)")),
    "heldout: --rows not applied": _layer(("tests/test_heldout.py",),
        ("dualarm_gym/experiments/heldout.py", "if rows is not None and row not in rows:", "if False:")),
    "policy search: a schedule scored on another's episodes": _layer(("tests/test_policy_search.py",),
        ("dualarm_gym/experiments/policy_search.py", "rows[:rows_used] = np.repeat(params, k, axis=0)",
         "rows[:rows_used] = np.tile(params, (k, 1, 1))")),
    "fallback: not latched": _layer(("tests/test_fallback.py",),
        ("agents/fallback.py", "        if self.fell_back is not None or probing:\n            return np.zeros_like(action), state",
         "        if self.fell_back == self._step - 1 or probing:\n            return np.zeros_like(action), state")),
    "fallback: the policy acts in the probe": _layer(("tests/test_fallback.py",),
        ("agents/fallback.py", "        if self.fell_back is not None or probing:\n",
         "        if self.fell_back is not None:\n")),
    "fallback: the probe checked on the policy's ranges": _layer(("tests/test_fallback.py",),
        ("agents/fallback.py",
         "lo, hi = (self._probe_lo, self._probe_hi) if self._step < self._probe else (self._lo, self._hi)",
         "lo, hi = self._lo, self._hi")),
    "fallback: fitted on the policy's actions in the probe": _layer(("tests/test_fallback.py",),
        ("agents/fallback.py", "                if step < probe:\n                    action = np.zeros_like(action)\n",
         "")),
    "fallback: the probe's ranges over the whole episode": _layer(("tests/test_fallback.py",),
        ("agents/fallback.py", '_ranges(probed, "in the probe")', '_ranges(probed + watched, "in the probe")')),
    "fallback: the probe kept whatever it costs": _layer(("tests/test_fallback.py",),
        ("dualarm_gym/experiments/fallback.py", 'kept = bool(rmse["with"] <= (1.0 + tolerance) * rmse["without"])',
         "kept = True")),
    "fallback: the probe's ranges on the policy's few episodes": _layer(("tests/test_fallback.py",),
        ("agents/fallback.py", "for k in range(episodes, max(episodes, probe_episodes) if probe else 0):",
         "for k in range(0):")),
    "fallback: its bound changed, the shipped fallbacks not fitted again": _layer(("tests/test_fallback.py",),
        ("agents/fallback.py", "OSCILLATION = 2.0\n", "OSCILLATION = 2.5\n")),
    "fallback: the oscillation not watched": _layer(("tests/test_fallback.py",),
        ("agents/fallback.py", "float(np.std(self._errors)) > self._max_std", "False")),
    "fallback: its file not read with the agent": _layer(("tests/test_fallback.py",),
        ("agents/agent_files.py", "        for extra in (ADAPTATION_FILE, FALLBACK_FILE):", "        for extra in (ADAPTATION_FILE,):")),
    "tare: a window that a contact overlaps runs on": _layer(("tests/test_run_safety.py",),
        ("dualarm_gym/envs/step_info.py", "    if bad.any():\n", "    if False:\n")),
    "shipped score rows: the schedule's actions scaled by 0.9": _layer(("tests/test_score_cards.py",),
        ("agents/schedule.py", 'return np.clip(np.einsum("nij,nj->ni", params[..., :-1], phi) + params[..., -1], -1.0, 1.0)',
         'return np.clip(0.9 * (np.einsum("nij,nj->ni", params[..., :-1], phi) + params[..., -1]), -1.0, 1.0)'),
        marker=None),
    "search cards: the command leaves out the episodes, step size and validation": _layer(
        ("tests/test_score_cards.py",),
        ("dualarm_gym/experiments/score_cards.py", "        robust += search_flags(rec)\n", ""),
        marker=None),
    "selection: the worst seed shipped": _layer(T_RESIDUAL,
        ("dualarm_gym/experiments/select.py", '    chosen = max(records, key=lambda r: r["best"])',
         '    chosen = min(records, key=lambda r: r["best"])')),
    "selection: the worst search seed shipped": _layer(("tests/test_select.py",),
        ("dualarm_gym/experiments/select.py", '    win = max(range(len(records)), key=lambda i: key(records[i]))',
         '    win = min(range(len(records)), key=lambda i: key(records[i]))')),
    "selection: the search seeds on other settings": _layer(("tests/test_select.py",),
        ("dualarm_gym/experiments/select.py", '        if r["settings"] != first["settings"]:',
         '        if False:')),
    "evaluation envs: one env whatever eval_envs says": _layer(("tests/test_residual_setup.py",),
        ("agents/training.py", "n_envs=n_eval, stagger=False)", "n_envs=1, stagger=False)")),
    "evaluation envs: staggered like the training envs": _layer(("tests/test_residual_setup.py",),
        ("agents/training.py", "n_envs=n_eval, stagger=False)", "n_envs=n_eval, stagger=None)")),
    "cut stagger: the first episodes not cut": _layer(("tests/test_action_hold.py",),
        ("agents/vec_env.py", "np.where(ahead > 0, max_steps - ahead, _NO_CUT)", "np.where(ahead > 0, max_steps, _NO_CUT)")),
    "cut stagger: every episode cut, not only the first": _layer(("tests/test_action_hold.py",),
        ("agents/vec_env.py", "                cut[cutting] = _NO_CUT\n", "")),
    "cut stagger: a hold runs past the cut": _layer(("tests/test_action_hold.py",),
        ("agents/vec_env.py", "going &= ~(venv.terminations | venv.truncations) & (venv.step_counts < cut)",
         "going &= ~(venv.terminations | venv.truncations)")),
    "cut stagger: training's envs staggered ahead whatever the mode": _layer(("tests/test_batched_rollouts.py",),
        ("agents/training.py", "spread = config.ppo.stagger_mode if spread else False", "spread = bool(spread)")),
    "batched step: the shared step counts not advanced": _layer(("tests/test_vector.py",),
        ("dualarm_gym/envs/vector.py", "            self._step_counts[stepped] += 1  # each env's", "            pass  # ")),
    "batched step: a refilled or diverged env's step counted twice": _layer(("tests/test_vector.py",),
        ("dualarm_gym/envs/vector.py", "env._finish_native_step(code, count=False)", "env._finish_native_step(code)")),
    "batched step: a closed env's freed context stepped": _layer(("tests/test_vector.py",),
        ("dualarm_gym/native/__init__.py", "NativeStep.closes[0] != self._closes_seen and not self._all_open()",
         "False")),
    "batch infos: a diverged env keeps its reward terms": _layer(("tests/test_vector.py",),
        ("dualarm_gym/envs/step_info.py", "            del infos[i][key]", "            pass")),
    "batch infos: numpy scalars for Python numbers": _layer(("tests/test_vector.py",),
        ("dualarm_gym/envs/step_info.py", "else values[key].tolist() for key", "else list(values[key]) for key")),
    "paired choice: the records' own validation decides": _layer(("tests/test_select.py",),
        ("dualarm_gym/experiments/select.py", 'key = (lambda r: r["paired"]["cvar"]) if paired',
         'key = (lambda r: r["best"]) if paired')),
    "paired choice: on the episodes the searches chose on": _layer(("tests/test_select.py",),
        ("dualarm_gym/experiments/select.py", 'start = VALIDATION_SEED + first["settings"]["validation_episodes"]',
         "start = VALIDATION_SEED")),
    "paired choice: the best episodes, not the worst": _layer(("tests/test_select.py",),
        ("dualarm_gym/experiments/select.py", '"cvar": float(policy_search.cvar(g, alpha))',
         '"cvar": -float(policy_search.cvar(-g, alpha))')),
    "evaluations: the unmoved zero action scored again": _layer(("tests/test_residual_setup.py",),
        ("agents/residual_setup.py", "            return not (bool(net.weight.any()) or bool(net.bias.any()))",
         "            return False")),
    "torch threads: the updates on one": _layer(("tests/test_training_behaviour.py",),
        ("agents/residual_setup.py", "    return _burn_in(ppo) + _update_threads(ppo)",
         "    return _burn_in(ppo)")),
    "batch infos: an env reset alone keeps its last time": _layer(("tests/test_vector.py",),
        ("dualarm_gym/envs/vector.py", "        self._times[i] = 0.0\n", "")),
    "action hold: one cycle short": _layer(("tests/test_action_hold.py",),
        ("agents/vec_env.py", "            for _ in range(self.hold - 1):", "            for _ in range(self.hold - 2):")),
    "action hold: an ended episode held on": _layer(("tests/test_action_hold.py",),
        ("agents/vec_env.py", "                venv.step_batch(self._actions, None if going.all() else going)",
         "                venv.step_batch(self._actions)")),
    "action hold: the agent decides every cycle": _layer(("tests/test_action_hold.py",),
        ("agents/policies.py", "        if self.hold > 1:  # a memoryless policy", "        if False:  # a memoryless policy")),
    "action hold: the rate in decisions": _layer(("tests/test_action_hold.py",),
        ("agents/training.py", "    rate = steps * config.ppo.action_hold / max(seconds, 1e-9)",
         "    rate = steps / max(seconds, 1e-9)")),
    "batched rollouts: no time limit bootstrapped": _layer(("tests/test_batched_rollouts.py",),
        ("agents/batched_rollouts.py", "                buffer.rewards[k, i] += model.gamma * value",
         "                pass")),
    "batched rollouts: the episode starts one step late": _layer(("tests/test_batched_rollouts.py",),
        ("agents/batched_rollouts.py", "        buffer.episode_starts[n_steps] = model._last_episode_starts",
         "        buffer.episode_starts[n_steps] = dones")),
    "batched rollouts: the clipped actions stored": _layer(("tests/test_batched_rollouts.py",),
        ("agents/batched_rollouts.py", "        buffer.actions[n_steps] = actions", "        buffer.actions[n_steps] = clipped_actions")),
    "batched rollouts: the observation statistics frozen": _layer(("tests/test_batched_rollouts.py",),
        ("agents/batched_rollouts.py", "            _update(norm.obs_rms, obs)", "            pass")),
    "batched rollouts: the returns' variance about zero": _layer(("tests/test_batched_rollouts.py",),
        ("agents/batched_rollouts.py", "    centred = batch - np.add.reduce(batch, axis=0, keepdims=True) / n",
         "    centred = batch.copy()")),
    "batched rollouts: the actor without its activation": _layer(("tests/test_batched_rollouts.py",),
        ("agents/batched_rollouts.py", "            h = self.activation(h @ weight + bias)", "            h = h @ weight + bias")),
    "batched rollouts: one noise draw for every step": _layer(("tests/test_batched_rollouts.py",),
        ("agents/batched_rollouts.py", "        actions = actor.mean(model._last_obs) + actor.std * noise[n_steps]",
         "        actions = actor.mean(model._last_obs) + actor.std * noise[0]")),
    "batched rollouts: an ended episode without its info": _layer(("tests/test_batched_rollouts.py",),
        ("agents/vec_env.py", "                infos[i] = venv.env_info(i)\n", "")),
    "batched rollouts: the deterministic action unclipped": _layer(("tests/test_batched_rollouts.py",),
        ("agents/batched_rollouts.py",
         "                return np.clip(actions, self.action_space.low, self.action_space.high), None",
         "                return actions, None")),
    "batched rollouts: a stochastic predict answered by the mean": _layer(("tests/test_batched_rollouts.py",),
        ("agents/batched_rollouts.py", "            if deterministic and state is None and batch:",
         "            if state is None and batch:")),
    "batched rollouts: the numpy actor never copied again": _layer(("tests/test_batched_rollouts.py",),
        ("agents/batched_rollouts.py", "            if cached is None or cached[0] != key:",
         "            if cached is None:")),
    "batched rollouts: the numpy actor saved with the model": _layer(("tests/test_batched_rollouts.py",),
        ("agents/batched_rollouts.py", '[*super()._excluded_save_params(), "_numpy_actor_cache"]',
         "[*super()._excluded_save_params()]")),
    "worker pool: the stop signal raised in its handler": _layer(("tests/test_interrupts.py",),
        ("dualarm_gym/console.py", "            request.signum = signum\n            return",
         "            request.signum = signum\n            raise KeyboardInterrupt")),
    "worker pool: a second signal recorded, not acted on": _layer(("tests/test_interrupts.py",),
        ("dualarm_gym/console.py", "        if request.signum is None:", "        if True:")),
    "training: the stop signal's note printed in its handler": _layer(("tests/test_train.py",),
        ("dualarm_gym/console.py", "            request.signum = signum\n            return",
         "            request.signum = signum\n            say(f'{signum}: saving a checkpoint')\n            return")),
    "training: an ignored SIGHUP taken over": _layer(("tests/test_train.py",),
        ("dualarm_gym/console.py", "else h is not signal.SIG_IGN)", "else True)")),
    "training: the stop signal's note never printed": _layer(("tests/test_train.py",),
        ("agents/training.py", "    if stop.signum is not None and not stop.noted:", "    if False:")),
    "worker pool: a signal after the last result forgotten": _layer(("tests/test_interrupts.py",),
        ("dualarm_gym/evaluation/workers.py", "            pool.check_stop()  # a signal after", "            pass  # a signal after")),
    "worker pool: the exit waits for a stuck manager thread": _layer(("tests/test_interrupts.py",),
        ("dualarm_gym/evaluation/workers.py", "    if not manager.is_alive():\n        return",
         "    if True:\n        return")),
    "worker pool: an ignored SIGHUP taken over": _layer(("tests/test_interrupts.py",),
        ("dualarm_gym/console.py", "(any(h is d for d in defaults) if only_defaults", "(h is not None if only_defaults")),
}  # fmt: skip

MUTATIONS: dict[str, Mutation] = (
    {name: Mutation(tuple(edits)) for name, edits in PHYSICS.items()} | LAYERS | LEARNING
)


def _scratch_copy() -> Path:
    """A copy of the working tree (tracked files and new ones git does not ignore), importable as
    ``dualarm_gym`` on its own (see the module docstring)."""
    listed = ["git", "ls-files", "--cached", "--others", "--exclude-standard"]
    files = subprocess.run(listed, cwd=ROOT, capture_output=True, text=True, check=True).stdout
    dest = Path(tempfile.mkdtemp(prefix="dualarm_mutants-"))
    for rel in files.splitlines():
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    for rel in ("tests/__pycache__",):
        shutil.rmtree(dest / rel, ignore_errors=True)
    for package, folder in MAPPED.items():
        (dest / package).symlink_to(Path("..") / folder, target_is_directory=True)
    return dest


def _env(scratch: Path) -> dict[str, str]:
    return {
        **os.environ,
        "DUALARM_GYM_CACHE_DIR": str(scratch / ".cache"),
        "MUJOCO_GL": "egl",
        # ahead of the editable install's finder, in the tests' child processes too
        "PYTHONPATH": os.pathsep.join([str(scratch), *filter(None, [os.environ.get("PYTHONPATH")])]),
        # a mutation and its restore can share a size and a second of mtime; never trust a .pyc
        "PYTHONDONTWRITEBYTECODE": "1",
    }


_PROBE = "import importlib, json, sys; print(json.dumps({m: importlib.import_module(m).__file__ for m in sys.argv[1:]}))"


def _preflight(scratch: Path) -> str | None:
    """``None`` where a child Python, run in the copy (as pytest is) and elsewhere (as the tests'
    child processes may be), imports ``dualarm_gym`` and its mapped packages from the copy; else
    what it imported from where."""
    modules = ["dualarm_gym", *(package.replace("/", ".") for package in MAPPED)]
    for cwd in (scratch, Path(tempfile.gettempdir())):
        cmd = [sys.executable, "-c", _PROBE, *modules]
        proc = subprocess.run(cmd, cwd=cwd, env=_env(scratch), capture_output=True, text=True)
        if proc.returncode != 0:
            return f"from {cwd}: {proc.stderr.strip().splitlines()[-1:]}"
        for module, file in json.loads(proc.stdout).items():
            if not Path(file).resolve().is_relative_to(scratch.resolve()):
                return f"from {cwd}, {module} is {file}, outside the copy {scratch}"
    return None


def _pytest_args(mutation: Mutation) -> list[str]:
    return [*(["-m", mutation.marker] if mutation.marker is not None else []), *mutation.tests]


def _run_tests(scratch: Path, args: list[str], timeout: float) -> tuple[bool, str]:
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *args]
    try:
        proc = subprocess.run(
            cmd, cwd=scratch, env=_env(scratch), capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired:
        return True, "timed out (counted as caught)"
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("FAILED") or ln.startswith("ERROR")]
    tail = proc.stdout.strip().splitlines() or proc.stderr.strip().splitlines() or ["no output"]
    return proc.returncode != 0, (lines[0] if lines else tail[-1])


def _mutated(scratch: Path, mutation: Mutation) -> dict[str, str]:
    """``{file: its mutated text}``; a ``ValueError`` where a snippet is not found exactly once or
    a mutated Python file does not compile (a syntax error is no behaviour caught)."""
    texts: dict[str, str] = {}
    for where, old, new in mutation.edits:
        room = (where,) if isinstance(where, str) else where
        counts = {}
        for rel in room:
            if not (scratch / rel).is_file():
                raise ValueError(f"{rel} does not exist")
            counts[rel] = (texts[rel] if rel in texts else (scratch / rel).read_text()).count(old)
        found = [rel for rel, n in counts.items() if n]
        if sum(counts.values()) != 1:
            raise ValueError(f"snippet found {sum(counts.values())} times in {list(room)}: {old[:60]!r}")
        rel = found[0]
        text = texts[rel] if rel in texts else (scratch / rel).read_text()
        texts[rel] = text.replace(old, new)
    for rel, text in texts.items():
        if rel.endswith(".py"):
            try:
                compile(text, rel, "exec")
            except SyntaxError as e:
                raise ValueError(f"the mutated {rel} does not compile: {e}") from e
    return texts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "-k",
        action="append",
        default=[],
        help="only mutations whose name contains this (repeatable: any of them)",
    )
    parser.add_argument("--timeout", type=float, default=600.0, help="per mutation [s]")
    parser.add_argument(
        "--snippets-only", action="store_true", help="check the list's snippets, run no tests"
    )
    args = parser.parse_args(argv)
    chosen = [name for name in MUTATIONS if not args.k or any(k in name for k in args.k)]
    scratch = _scratch_copy()
    try:
        return _check(scratch, chosen, args.timeout, args.snippets_only)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _check(scratch: Path, chosen: list[str], timeout: float, snippets_only: bool = False) -> int:
    print(f"scratch copy: {scratch}; {len(chosen)} mutations", flush=True)
    problem = _preflight(scratch)
    if problem is not None:
        print(f"preflight failed (the copy must import itself, or its mutations go untested): {problem}")
        return 2
    stale = []
    for name in chosen:  # every snippet, before minutes of tests
        try:
            _mutated(scratch, MUTATIONS[name])
        except ValueError as e:
            stale.append(f"{name}: {e}")
    if stale:
        print("\n".join([*stale, f"{len(stale)} mutations do not apply; fix the list"]))
        return 2
    if snippets_only:
        print(f"every snippet of the {len(chosen)} mutations is found exactly once")
        return 0
    # each test selection once, unmutated: a suite that fails already would catch everything
    for selection in dict.fromkeys(tuple(_pytest_args(MUTATIONS[name])) for name in chosen):
        start = time.perf_counter()
        failed, last = _run_tests(scratch, list(selection), timeout)
        if failed:
            print(f"the unmutated tests fail, nothing to check: {' '.join(selection)}: {last}")
            return 2
        print(f"unmutated, passes ({time.perf_counter() - start:.0f} s): {' '.join(selection)}", flush=True)
    survivors = []
    for i, name in enumerate(chosen, 1):
        mutation = MUTATIONS[name]
        texts = _mutated(scratch, mutation)
        originals = {rel: (scratch / rel).read_text() for rel in texts}
        start = time.perf_counter()
        try:
            for rel, text in texts.items():
                (scratch / rel).write_text(text)
            caught, detail = _run_tests(scratch, _pytest_args(mutation), timeout)
        finally:
            for rel, text in originals.items():
                (scratch / rel).write_text(text)
        verdict = "caught" if caught else "SURVIVED"
        print(
            f"[{i}/{len(chosen)}] {verdict:8} {name}  ({time.perf_counter() - start:.0f} s) {detail}",
            flush=True,
        )
        if not caught:
            survivors.append(name)
    print(
        f"{len(chosen) - len(survivors)} of {len(chosen)} mutations caught; survivors: {survivors or 'none'}"
    )
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
