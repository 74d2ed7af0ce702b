"""A curated mutation check: deliberate breakages of the physics, applied one at a time to a
scratch copy of the repository, each of which the test suite must catch.

    .venv/bin/python scripts/mutation_check.py            # all mutations (several minutes)
    .venv/bin/python scripts/mutation_check.py -k psi     # those whose name contains "psi"

Each mutation replaces one exact snippet of one file (it is an error if the snippet is not found
exactly once, so the list cannot silently go stale), then runs the behaviour tests on the scratch
copy with its own compiled-step cache. A mutation the tests do not catch is a *survivor*; the
script lists them and exits 1 if there are any. It is not part of CI (it takes minutes); its
last result is recorded in docs/testing.md.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TESTS = [
    "tests/test_behaviour.py",
    "tests/test_native.py",
    "tests/test_control.py",
    "tests/test_env.py",
    "tests/test_layout.py",
    "tests/test_tasks.py",
    "tests/test_fri.py",
]
PY = "dualarm_gym/control.py"
C = "dualarm_gym/native/dualarm_step.c"
TASKS = "dualarm_gym/tasks/__init__.py"
ENV = "dualarm_gym/envs/dual_arm_env.py"

# name -> the edits that make it, (file, exact snippet, replacement). A behaviour the two backends
# share is broken in both at once, the same way, so that the cross-backend equality tests cannot
# catch it and only a test of the behaviour itself can.
MUTATIONS: dict[str, list[tuple[str, str, str]]] = {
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
        (PY, "moment = moment + np.cross(p_sensor - data.site_xpos[tool.ee_site], force)", "moment = moment"),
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
        (PY, "(target.force if g.force_feedforward else 0.0)", "0.0"),
        (C, "(c->force_feedforward[0] ? c->t_force[0] : 0.0)", "0.0"),
    ],
    "action not clipped": [
        (ENV, "action = np.clip(action, -1.0, 1.0)", "action = action"),
        (C, "action[i] = fmin(fmax(c->action[i], -1.0), 1.0);", "action[i] = c->action[i];"),
    ],
    "action axes swapped (the layout table)": [
        ("dualarm_gym/layout.py", '    ("stiffness_rx", 3),\n    ("stiffness_ry", 4),',
         '    ("stiffness_rx", 4),\n    ("stiffness_ry", 3),'),
    ],
    "no divergence check": [
        (ENV, "np.abs(d.qvel).max() < MAX_JOINT_SPEED", "True"),
        (C, "if (!(fabs(d->qvel[i]) < c->max_joint_speed[0])) diverged = 1;", "(void)i;"),
    ],
    "force ramp dropped": [
        (TASKS, "force = self.force * min(1.0, t / self.force_ramp)", "force = self.force * 1.0"),
        (C, "c->task_force[0] * fmin(1.0, t / ramp)", "c->task_force[0]"),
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
        (ENV, "wrench = wrench + row[0:6] + self.robot.ft_bias", "wrench = wrench + self.robot.ft_bias"),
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


def _scratch_copy() -> Path:
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    dest = Path(tempfile.mkdtemp(prefix="dualarm_mutants-"))
    for rel in files.splitlines():
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    for rel in ("tests/__pycache__",):
        shutil.rmtree(dest / rel, ignore_errors=True)
    return dest


def _run_tests(scratch: Path, timeout: float) -> tuple[bool, str]:
    env = {**os.environ, "DUALARM_GYM_CACHE_DIR": str(scratch / ".cache"), "MUJOCO_GL": "egl"}
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-m", "not slow", "-p", "no:cacheprovider", *TESTS]
    try:
        proc = subprocess.run(cmd, cwd=scratch, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return True, "timed out (counted as caught)"
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("FAILED") or ln.startswith("ERROR")]
    return proc.returncode != 0, (lines[0] if lines else proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-k", default="", help="only mutations whose name contains this")
    parser.add_argument("--timeout", type=float, default=600.0, help="per mutation [s]")
    args = parser.parse_args(argv)
    chosen = [name for name in MUTATIONS if args.k in name]
    scratch = _scratch_copy()
    print(f"scratch copy: {scratch}; {len(chosen)} mutations; tests: {' '.join(TESTS)}", flush=True)
    failed, last = _run_tests(scratch, args.timeout)
    if failed:
        print(f"the unmutated suite fails, nothing to check: {last}")
        return 2
    survivors = []
    for i, name in enumerate(chosen, 1):
        originals = {}
        for rel, old, new in MUTATIONS[name]:
            path = scratch / rel
            text = originals.setdefault(rel, path.read_text()) if rel not in originals else path.read_text()
            if text.count(old) != 1:
                for r, t in originals.items():
                    (scratch / r).write_text(t)
                print(
                    f"[{i}/{len(chosen)}] {name}: snippet found {text.count(old)} times in {rel}; fix the list"
                )
                return 2
            path.write_text(text.replace(old, new))
        start = time.perf_counter()
        try:
            caught, detail = _run_tests(scratch, args.timeout)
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
    shutil.rmtree(scratch, ignore_errors=True)
    print(
        f"{len(chosen) - len(survivors)} of {len(chosen)} mutations caught; survivors: {survivors or 'none'}"
    )
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
