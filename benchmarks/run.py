"""Measure dualarm_gym's costs as ratios, in one run, and print them next to their targets.

    python -m benchmarks.run [--quick] [--skip-robosuite] [--only SECTION ...] [--out results.json]
    python benchmarks/run.py ...           (the same)

Sections: (1) env step vs the bare ``mj_step`` calls it contains, at 125 Hz and 1 kHz, and on the
other dual-arms (Panda, iiwa, UR5e pairs) at 125 Hz;
(2) the controller update and its stages; (3) vector envs and PPO with 1 and 2 workers;
(4) robosuite's TwoArmLift at the same control rate, in a virtual environment of its own that this
script creates once (robosuite 1.5 needs mujoco < 3.9); (5) resident memory over many steps;
(6) the batched native vector env (threads, pool, against SubprocVecEnv) and PPO end to end on it.
The machine and the exact command are printed and stored in the JSON. A full run takes a few
minutes on 2 cores (plus the one-off robosuite install); ``--quick`` well under one and skips
robosuite. Timings are medians of repeats after a warm-up; other load on the machine shows in them
(the load average at the start is recorded).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

if __package__ in (None, ""):  # run as ``python benchmarks/run.py``
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks import common  # noqa: E402
from benchmarks.common import ENV_ID, INSERTION_ID  # noqa: E402

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parent
DEFAULT_ROBOSUITE_VENV = HERE / ".robosuite_venv"
ROBOSUITE_REQUIREMENTS = ("robosuite==1.5.*", "mujoco>=3.3,<3.9", "numpy")


@dataclasses.dataclass(frozen=True)
class Sizes:
    """How much each section measures (steps, calls, repeats)."""

    overhead_125: tuple[int, int, int]  # timed env steps, warm-up steps, repeats
    overhead_1k: tuple[int, int, int]
    controller: tuple[int, int]  # calls per repeat, repeats
    vector: tuple[int, int, int]  # vector steps per repeat, warm-up steps, repeats
    ppo: tuple[int, int, int]  # total timesteps, rollout size (summed over envs), minibatch
    memory: tuple[int, int]  # steps, sample interval
    robosuite: tuple[int, int, int]  # steps, warm-up steps, repeats
    batch: tuple[int, int, int]  # vector steps per block (16 envs), warm-up steps, repeats
    ceiling: tuple[float, int]  # seconds per process run, repeats
    ppo_fast: int  # rollouts of the fast PPO configuration to time


SIZES = {
    "full": Sizes(
        (1000, 100, 5),
        (3000, 500, 5),
        (2000, 7),
        (500, 100, 9),
        (8192, 2048, 256),
        (100_000, 10_000),
        (2000, 200, 3),
        (100, 20, 9),
        (3.0, 3),
        6,
    ),
    "quick": Sizes(
        (300, 50, 3),
        (600, 100, 3),
        (500, 3),
        (300, 20, 2),
        (1024, 512, 128),
        (10_000, 1000),
        (300, 50, 2),
        (40, 10, 3),
        (1.5, 1),
        2,
    ),
    # For the smoke test: every code path, no meaningful numbers.
    "tiny": Sizes(
        (30, 5, 1),
        (30, 5, 1),
        (20, 1),
        (20, 2, 1),
        (128, 64, 64),
        (200, 100),
        (20, 5, 1),
        (3, 1, 1),
        (0.2, 1),
        1,
    ),
}


@dataclasses.dataclass(frozen=True)
class Target:
    name: str
    op: str  # "<=" or ">="
    bound: float
    unit: str = "x"

    def met(self, value: float | None) -> bool | None:
        if value is None:
            return None
        if self.op == "<=":
            return bool(value <= self.bound)
        return bool(value >= self.bound)

    def text(self) -> str:
        return f"{self.op} {self.bound:g}{self.unit}"


TARGETS = {
    "overhead_125": Target("env overhead at 125 Hz", "<=", 1.25),
    "overhead_125_issue3": Target("env overhead at 125 Hz (issue 3)", "<=", 1.5),
    "overhead_1k": Target("env overhead at 1 kHz", "<=", 3.0),
    "overhead_125_fri": Target("env overhead at 125 Hz, robot=fri", "<=", 1.5),
    "overhead_125_robots": Target("env overhead at 125 Hz, the other dual-arms (issue 23)", "<=", 1.25),
    "overhead_125_insertion": Target("env overhead at 125 Hz, DualArmInsertion-v0 (issue 30)", "<=", 1.25),
    "controller_us": Target("controller update", "<=", 30.0, " us"),
    "vector_2_over_1": Target("2 workers vs 1", ">=", 1.7),
    "ours_over_robosuite": Target("ours / robosuite", ">=", 10.0),
    "memory_growth_pct": Target("memory growth", "<=", 5.0, " %"),
    "batch_2_over_1": Target("batched env, 16 envs, 2 threads vs 1", ">=", 1.85),
    "batch_over_subproc": Target("batched env (16 envs, 2 threads) vs SubprocVecEnv (2 workers)", ">=", 3.0),
    "ppo_fast_steps_per_s": Target("PPO end to end, fast configuration", ">=", 5000.0, " steps/s"),
}


def _verdict(met: bool | None) -> str:
    return {True: "met", False: "NOT MET", None: "n/a"}[met]


def _fmt(value: float | None, spec: str = ".1f", suffix: str = "") -> str:
    return "n/a" if value is None else f"{value:{spec}}{suffix}"


class Report:
    """Collects results, printed lines and target checks."""

    def __init__(self):
        self.results: dict = {}
        self.checks: list[dict] = []
        self.failed_sections: list[str] = []

    def line(self, text: str = "") -> None:
        print(text, flush=True)

    def check(self, key: str, label: str, value: float | None) -> str:
        target = TARGETS[key]
        met = target.met(value)
        self.checks.append({"key": key, "what": label, "value": value, "target": target.text(), "met": met})
        return f"target {target.text()}: {_verdict(met)}"

    def section(self, key: str, title: str, fn) -> None:
        self.line()
        self.line(title)
        t0 = time.perf_counter()
        try:
            fn()
        except Exception as exc:  # report and go on: one broken section must not hide the others
            self.failed_sections.append(key)
            self.results[key] = {"error": f"{type(exc).__name__}: {exc}"}
            self.line(f"   FAILED: {type(exc).__name__}: {exc}")
            traceback.print_exc()
        self.results.setdefault(key, {})
        if isinstance(self.results[key], dict):
            self.results[key]["section_wall_s"] = round(time.perf_counter() - t0, 2)


# -- sections ---------------------------------------------------------------------------------
def run_overhead(rep: Report, sizes: Sizes) -> None:
    from benchmarks import overhead

    out = {}
    rep.line(f"   {'rate':<8}{'env':<11}{'env step':>11}{'bare mj_step x n':>22}{'ratio':>9}   target")
    cases = [
        ("125 Hz", 125, "ideal", "lwr", sizes.overhead_125, ("overhead_125", "overhead_125_issue3")),
        ("1 kHz", 1000, "ideal", "lwr", sizes.overhead_1k, ("overhead_1k",)),
        ("fri 125", 125, "fri", "lwr", sizes.overhead_125, ("overhead_125_fri",)),
    ]
    for arm in ("panda", "iiwa", "ur5e", "iiwa_ur5e"):  # robots.ARM_MODELS and the mixed pair
        cases.append((f"{arm} 125", 125, "ideal", arm, sizes.overhead_125, ("overhead_125_robots",)))
    cases.append(("insertion", 125, "ideal", "lwr", sizes.overhead_125, ("overhead_125_insertion",)))
    for label, hz, robot, robot_model, (n, warm, reps), keys in cases:
        env_id = INSERTION_ID if label == "insertion" else ENV_ID
        r = overhead.measure(hz, n, warm, reps, robot=robot, robot_model=robot_model, env_id=env_id)
        name = str(hz) if robot == "ideal" else f"{hz}_{robot}"
        name = name if robot_model == "lwr" else f"{hz}_{robot_model}"
        out[f"{hz}_insertion" if label == "insertion" else name] = r
        k = r["physics_steps_per_env_step"]
        for variant in ("unwrapped", "wrapped"):
            v = r[variant]
            verdicts = "; ".join(
                rep.check(key, f"overhead ratio {label} {variant}", v["ratio"]) for key in keys
            )
            bare = f"{k:g} x {v['mj_step_us']:.2f} = {v['bare_mj_steps_us']:.1f} us"
            rep.line(
                f"   {label:<8}{variant:<11}{v['env_step_us']:>8.1f} us{bare:>22}"
                f"{v['ratio']:>8.2f}x   {verdicts}"
            )
        rep.line(
            f"   {label}: {n} steps x {reps} repeats; {r['backend']} step; "
            f"wrappers {'+'.join(r['wrappers']) or 'none'}; "
            f"replay follows the env's trajectory to {r['replay_max_qpos_deviation']:.1e} (max |qpos| gap)"
        )
    rep.results["overhead"] = out


def run_controller(rep: Report, sizes: Sizes) -> None:
    from benchmarks import controller

    calls, reps = sizes.controller
    n = controller.measure_native(calls, reps)
    r = controller.measure(calls, reps)
    rep.results["controller"] = r
    rep.results["controller_native"] = n
    if n["total_us"] is not None:
        rep.line(
            f"   controller update, compiled step (the env's default): {_fmt(n['total_us'], '.2f', ' us')}   "
            + rep.check("controller_us", "controller update [us]", n["total_us"])
        )
        rep.line("   its stages, each called from Python on its own:")
        for name, value in n["stages_us"].items():
            rep.line(f"     {name:<52}{_fmt(value, '6.2f', ' us')}")
    else:
        rep.line(f"   compiled step n/a: {n['errors']}")
    verdict = (
        ""
        if n["total_us"] is not None
        else "   " + rep.check("controller_us", "controller update [us]", r["total_us"])
    )
    rep.line(
        "   numpy reference (tool_wrench + RelativeController.torque): "
        f"{_fmt(r['total_us'], '.1f', ' us')}{verdict}"
    )
    rep.line(f"   numpy kinematics.relative_state alone: {_fmt(r['relative_state_us'], '.1f', ' us')}")


def run_vector(rep: Report, sizes: Sizes) -> None:
    from benchmarks import vector

    steps, warm, reps = sizes.vector
    out: dict = {}
    rep.line(
        f"   125 Hz, zero action, env steps/s summed over workers ({steps} vector steps x {reps}, "
        "1 and 2 workers alternating; ratio = median of the paired ratios)"
    )
    for key, label, fn in (
        ("gym_async", "gymnasium AsyncVectorEnv", vector.gym_async),
        ("sb3_subproc", "SB3 SubprocVecEnv", vector.sb3_subproc),
    ):
        r = fn(steps, warm, reps)
        one, two, ratio = r["1"], r["2"], r["ratio_2_over_1"]
        out[key] = r
        rep.line(
            f"   {label:<26} 1 worker {one['steps_per_s']:7.0f}/s  2 workers {two['steps_per_s']:7.0f}/s  "
            f"ratio {ratio:.2f}x   " + rep.check("vector_2_over_1", f"{label} 2 vs 1 workers", ratio)
        )
    noop = vector.sb3_subproc_noop(steps, warm, reps)
    out["sb3_subproc_noop"] = noop
    rep.line(
        f"   {'SubprocVecEnv, no-op env':<26} 1 worker {noop['1']['steps_per_s']:7.0f}/s  2 workers "
        f"{noop['2']['steps_per_s']:7.0f}/s  (the machinery's ceiling: "
        f"{1e6 / noop['1']['steps_per_s']:.0f} us per round trip with 1 worker)"
    )
    total, rollout, batch = sizes.ppo
    p1 = vector.ppo(1, total, rollout, batch)
    p2 = vector.ppo(2, total, rollout, batch)
    ratio = p2["steps_per_s"] / p1["steps_per_s"]
    out["ppo"] = {"1": p1, "2": p2, "ratio_2_over_1": ratio}
    rep.line(
        f"   {'PPO MlpPolicy learn()':<26} n_envs=1 {p1['steps_per_s']:7.0f}/s  "
        f"n_envs=2 {p2['steps_per_s']:7.0f}/s  ratio {ratio:.2f}x   (no target)"
    )
    rep.line(
        f"   PPO: {total} timesteps, rollout {rollout}, batch {p1['batch_size']}, {p1['n_epochs']} epochs, "
        f"torch threads {p1['torch_threads']}; n_envs=1 {p1['vec_env']}, n_envs=2 {p2['vec_env']}"
    )
    rep.results["vector"] = out


def ensure_robosuite_venv(venv: Path, install_timeout_s: float) -> Path:
    """The Python of a virtual environment with robosuite 1.5 and mujoco < 3.9, created if missing."""
    python = venv / "bin" / "python"
    probe = [str(python), "-c", "import robosuite, mujoco"]
    if python.exists() and subprocess.run(probe, capture_output=True, timeout=300).returncode == 0:
        return python
    print(f"   creating {venv} (one-off; pip install {' '.join(ROBOSUITE_REQUIREMENTS)}) ...", flush=True)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "venv", "--clear", str(venv)], check=True, capture_output=True)
    log = venv / "install.log"
    with open(log, "w") as f:
        proc = subprocess.run(
            [str(python), "-m", "pip", "install", *ROBOSUITE_REQUIREMENTS],
            stdout=f,
            stderr=subprocess.STDOUT,
            timeout=install_timeout_s,
        )
    if proc.returncode != 0 or subprocess.run(probe, capture_output=True, timeout=300).returncode != 0:
        tail = log.read_text(errors="replace").strip().splitlines()[-8:]
        raise RuntimeError(
            f"pip install failed (exit {proc.returncode}); see {log}:\n      " + "\n      ".join(tail)
        )
    print(f"   created in {time.perf_counter() - t0:.0f} s", flush=True)
    return python


def run_robosuite(rep: Report, sizes: Sizes, args) -> None:
    ours = rep.results.get("overhead", {}).get("125", {}).get("wrapped", {}).get("env_steps_per_s")
    out: dict = {
        "ours_steps_per_s": ours,
        "ours": "DualArmTable-v0 via gym.make, 125 Hz, 8 physics steps at 1 kHz",
    }
    rep.results["robosuite"] = out
    if args.skip_robosuite:
        out["skipped"] = True
        rep.line("   skipped (--skip-robosuite or --quick)")
        return
    try:
        python = ensure_robosuite_venv(Path(args.robosuite_venv), args.robosuite_install_timeout)
    except Exception as exc:  # no network, no wheel for this Python, ...: say so and go on
        out["error"] = f"robosuite venv unavailable: {type(exc).__name__}: {exc}"
        rep.line(f"   robosuite NOT MEASURED: {out['error']}")
        rep.check("ours_over_robosuite", "ours / robosuite env steps per s", None)
        return
    steps, warm, reps = sizes.robosuite
    with tempfile.TemporaryDirectory() as tmp:
        result_file = Path(tmp) / "robosuite.json"
        cmd = [
            str(python),
            str(HERE / "robosuite_bench.py"),
            "--steps",
            str(steps),
            "--warmup",
            str(warm),
            "--repeats",
            str(reps),
            "--control-freq",
            "125",
            "--out",
            str(result_file),
        ]
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp, env=env)
        if proc.returncode != 0 or not result_file.exists():
            out["error"] = f"robosuite run failed (exit {proc.returncode}): {proc.stderr.strip()[-1500:]}"
            rep.line(f"   robosuite NOT MEASURED: {out['error']}")
            rep.check("ours_over_robosuite", "ours / robosuite env steps per s", None)
            return
        theirs = json.loads(result_file.read_text())
    out.update(theirs=theirs, python=str(python))
    ratio = ours / theirs["steps_per_s"] if ours else None
    out["ratio_ours_over_robosuite"] = ratio
    rep.line(
        f"   robosuite {theirs['robosuite']} (mujoco {theirs['mujoco']}) TwoArmLift, 2 Pandas, "
        f"{'/'.join(theirs['arm_controllers'])}, control_freq 125: {theirs['steps_per_s']:.0f} steps/s "
        f"({theirs['physics_steps_per_env_step']} physics steps of {theirs['physics_timestep_s'] * 1e3:g} ms)"
    )
    rep.line(f"   ours (gym.make, 125 Hz, 8 physics steps of 1 ms): {_fmt(ours, '.0f', ' steps/s')}")
    rep.line(
        f"   ratio ours/robosuite {_fmt(ratio, '.2f', 'x')}   "
        + rep.check("ours_over_robosuite", "ours / robosuite env steps per s", ratio)
    )


def run_memory(rep: Report, sizes: Sizes) -> None:
    from benchmarks import memory

    steps, every = sizes.memory
    r = memory.measure(steps, every)
    rep.results["memory"] = r
    mib = " ".join(f"{x / 1024:.1f}" for x in r["rss_kib"])
    rep.line(
        f"   one env (gym.make, 125 Hz) in a fresh process, {steps} steps, RSS every {every} [MiB]: {mib}"
    )
    rep.line(
        f"   memory growth {r['growth_pct']:+.2f} % (max {r['max_growth_pct']:+.2f} %) over "
        f"{r['episodes']} episodes   "
        + rep.check("memory_growth_pct", "memory growth [%]", abs(r["growth_pct"]))
    )


def run_batch(rep: Report, sizes: Sizes) -> None:
    from benchmarks import batch
    from dualarm_gym.agents import training

    steps, warm, reps = sizes.batch
    out: dict = {}
    rep.results["batch"] = out
    n = batch.NUM_ENVS
    rep.line(
        f"   gym.make_vec({common.ENV_ID}, num_envs={n}), 125 Hz, zero action; contenders open at once and "
        f"timed in alternating blocks ({steps} vector steps x {reps}); ratio = median of the paired ratios"
    )
    t = batch.threads(steps, warm, reps)
    out["threads"] = t
    rates = {k: v["steps_per_s"] for k, v in t["rates"].items()}
    rep.line(
        f"   1 thread {rates['1 thread']:7.0f}/s   2 threads (pool) {rates['2 threads (pool)']:7.0f}/s   "
        f"2 threads (spawn) {rates['2 threads (spawn)']:7.0f}/s"
    )
    rep.line(
        f"   2 threads vs 1: {t['ratio_2_over_1']:.2f}x   "
        + rep.check("batch_2_over_1", "batched 16 envs, 2 threads vs 1", t["ratio_2_over_1"])
    )
    rep.line(
        f"   threads made per step instead of the pool: {t['ratio_spawn_2_over_1']:.2f}x over 1 thread; "
        f"pool / spawn {t['ratio_pool_over_spawn']:.3f}x"
    )
    seconds, creps = sizes.ceiling
    c = batch.process_ceiling(seconds, creps)
    out["process_ceiling"] = c
    rep.line(
        f"   this machine's ceiling now: two independent processes ({n} envs, 1 thread each) "
        f"{c['two_processes_steps_per_s']:.0f}/s vs one alone {c['alone_steps_per_s']:.0f}/s "
        f"= {c['ratio']:.2f}x "
        f"(runs: {', '.join(f'{r:.2f}' for r in c['ratios'])})"
    )
    s = batch.against_subproc(steps, warm, reps)
    out["subproc"] = s
    r = {k: v["steps_per_s"] for k, v in s["rates"].items()}
    rep.line(
        f"   batched {r['batched']:7.0f}/s   its SB3 adapter {r['sb3 adapter']:7.0f}/s   "
        f"SubprocVecEnv (2 workers, 1 env each) {r['SubprocVecEnv x2']:7.0f}/s"
    )
    rep.line(
        f"   batched vs SubprocVecEnv: {s['ratio_batched_over_subproc']:.2f}x (SB3 adapter "
        f"{s['ratio_adapter_over_subproc']:.2f}x)   "
        + rep.check("batch_over_subproc", "batched vs SubprocVecEnv x2", s["ratio_batched_over_subproc"])
    )
    ppo, _ = training.load_hyperparams(common.ENV_ID, batch.FAST_HYPERPARAMS)
    rollout = ppo.n_envs * ppo.n_steps
    p = batch.ppo(
        sizes.ppo_fast * rollout,
        num_envs=ppo.n_envs,
        n_steps=ppo.n_steps,
        batch_size=min(ppo.batch_size, rollout),
        n_epochs=ppo.n_epochs,
        torch_threads=ppo.torch_threads,
        net_arch=ppo.net_arch,
    )
    out["ppo_fast"] = p
    rep.line(
        f"   PPO learn() with {batch.FAST_HYPERPARAMS.name} "
        f"({ppo.n_envs} batched envs x {ppo.n_steps} steps, "
        f"minibatch {p['batch_size']}, {ppo.n_epochs} epochs, {ppo.torch_threads} torch thread(s)): "
        f"{p['timesteps']} steps in {p['wall_s']:.1f} s = {p['steps_per_s']:.0f} steps/s   "
        + rep.check("ppo_fast_steps_per_s", "PPO end to end [steps/s]", p["steps_per_s"])
    )
    rep.line(
        "   time to target (30 % force-RMSE cut in <= 2 min, 3 seeds): python -m benchmarks.time_to_target"
    )


# -- entry point -------------------------------------------------------------------------------
SECTIONS = ("overhead", "controller", "vector", "robosuite", "memory", "batch")


def parse_args(argv: list[str] | None):
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="smoke run: fewer steps, no robosuite")
    parser.add_argument(
        "--sizes", choices=sorted(SIZES), help="measurement sizes (default full; quick with --quick)"
    )
    parser.add_argument("--skip-robosuite", action="store_true", help="do not create/run the robosuite venv")
    parser.add_argument("--robosuite-venv", default=str(DEFAULT_ROBOSUITE_VENV), help="its location")
    parser.add_argument("--robosuite-install-timeout", type=float, default=1800, help="[s]")
    parser.add_argument("--out", help="write the results as JSON to this file")
    parser.add_argument(
        "--only",
        nargs="+",
        choices=SECTIONS,
        metavar="SECTION",
        help=f"run these sections alone: {', '.join(SECTIONS)}",
    )
    args = parser.parse_args(argv)
    if args.sizes is None:
        args.sizes = "quick" if args.quick else "full"
    if args.quick:
        args.skip_robosuite = True
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    sizes = SIZES[args.sizes]
    command = shlex.join(getattr(sys, "orig_argv", [sys.executable, *sys.argv]))
    machine = common.machine_info()
    rep = Report()
    t_start = time.perf_counter()
    rep.line(f"dualarm_gym benchmarks ({args.sizes} sizes)")
    rep.line(f"command: {command}   (cwd {os.getcwd()})")
    rep.line(
        f"machine: {machine['cpu_model']}, {machine['cpu_count']} cores ({machine['usable_cores']} usable), "
        f"load {machine['loadavg_at_start']}, idle cores {_fmt(machine['idle_cores_at_start'], '.2f')}"
    )
    rep.line(
        f"software: Python {machine['python']}, mujoco {machine['mujoco']}, "
        f"numpy {machine['numpy']}, gymnasium {machine['gymnasium']}, "
        f"stable-baselines3 {machine['stable-baselines3']}, torch {machine['torch']}"
    )
    idle = machine["idle_cores_at_start"]
    if idle is not None and idle < 0.9 * machine["cpu_count"]:
        rep.line(
            f"WARNING: only {idle:.2f} of {machine['cpu_count']} cores were idle before the run: other"
            " processes skew these timings, scaling over workers most"
        )
    cfg = ", ".join(f"{k}={v}" for k, v in common.ENV_KWARGS.items())
    sections = {
        "overhead": (
            f"1. Env overhead: {common.ENV_ID} ({cfg}, zero action) step / its bare mj_step calls",
            lambda: run_overhead(rep, sizes),
        ),
        "controller": ("2. Controller update on a state in contact", lambda: run_controller(rep, sizes)),
        "vector": ("3. Vectorised throughput", lambda: run_vector(rep, sizes)),
        "robosuite": (
            "4. Against robosuite TwoArmLift (OSC), env steps/s at 125 Hz control",
            lambda: run_robosuite(rep, sizes, args),
        ),
        "memory": ("5. Memory", lambda: run_memory(rep, sizes)),
        "batch": ("6. Batched native vector env and PPO in minutes", lambda: run_batch(rep, sizes)),
    }
    for key in args.only or SECTIONS:
        rep.section(key, *sections[key])

    rep.line()
    met = sum(c["met"] is True for c in rep.checks)
    rep.line(f"Targets: {met} of {len(rep.checks)} met")
    for c in rep.checks:
        rep.line(
            f"   [{_verdict(c['met']):>7}] {c['what']}: {_fmt(c['value'], '.2f')} (target {c['target']})"
        )
    if rep.failed_sections:
        rep.line(f"FAILED sections: {', '.join(rep.failed_sections)}")
    wall = time.perf_counter() - t_start
    machine["idle_cores_at_end"] = common.idle_cores()
    rep.line(
        f"total wall time {wall:.0f} s; idle cores after the run {_fmt(machine['idle_cores_at_end'], '.2f')}"
    )
    if args.out:
        doc = {
            "command": command,
            "argv": list(getattr(sys, "orig_argv", sys.argv)),
            "cwd": os.getcwd(),
            "sizes": args.sizes,
            "sizes_detail": dataclasses.asdict(sizes),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(time.time() - wall)),
            "wall_s": round(wall, 1),
            "machine": machine,
            "env": {"id": common.ENV_ID, **common.ENV_KWARGS},
            "results": rep.results,
            "targets": rep.checks,
            "failed_sections": rep.failed_sections,
        }
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(doc, indent=2, default=float) + "\n")
        rep.line(f"results written to {args.out}")
    return 1 if rep.failed_sections else 0


if __name__ == "__main__":
    sys.exit(main())
