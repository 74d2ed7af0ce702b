"""Experiment III, DualArmInsertion-v0: the env checkers, both backends over whole episodes to
the success, success only at the depth it claims (read from MuJoCo's site poses), the held block's
pose error where the drawn condition puts it (and the controller not told), the metrics and the
study's table."""

import dataclasses
import json
import math
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from test_native import _assert_same_rollout

import dualarm_gym  # noqa: F401  (registers the ids)
from dualarm_gym import model as dam_model
from dualarm_gym import tasks
from dualarm_gym.conditions import CONDITION_PRESETS
from dualarm_gym.envs import DualArmEnv
from dualarm_gym.evaluation import stats
from dualarm_gym.evaluation.metrics import LOG_COLUMNS, insertion_metrics
from dualarm_gym.experiments import insertion

ENV_ID = "DualArmInsertion-v0"


def _local(env, site, frame):
    m, d = env.model, env.data
    r = d.site_xmat[m.site(frame).id].reshape(3, 3)
    return r.T @ (d.site_xpos[m.site(site).id] - d.site_xpos[m.site(frame).id])


def test_both_env_checkers_pass():
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(ENV_ID)
    gym_check(env.unwrapped, skip_render_check=True)
    sb3_check(env.unwrapped, warn=True)
    env.close()


def _to_the_end(backend, jacobian="JR", seed=0, **kwargs):
    env = DualArmEnv(task="insertion", jacobian=jacobian, gains="tuned", backend=backend, **kwargs)
    env.reset(seed=seed)
    depth_before = None
    for k in range(env.max_steps):
        depth_before = _local(env, "peg_tip", "hole_bottom")[1]
        _, _, terminated, truncated, info = env.step(np.zeros(6, np.float32))
        if terminated or truncated:
            out = (k, info["is_success"], depth_before, _local(env, "peg_tip", "hole_bottom"))
            env.close()
            return out
    raise AssertionError("the time limit ends every episode")


def test_the_aligned_peg_is_inserted_and_success_is_at_the_claimed_depth():
    """With the block where the controller believes it, J_R inserts the peg: the episode ends
    ``terminated`` with ``is_success`` at the first step where the peg's end face is within 2 mm of
    the hole's bottom (MuJoCo's site poses), not before, and inside the hole's opening."""
    k, success, depth_before, local = _to_the_end("native")
    box = tasks.TASKS["insertion"].success
    assert success and k * 0.008 < 5.0
    assert local[1] <= box.high[1] and depth_before > box.high[1]
    assert np.all(np.abs(local[[0, 2]]) <= 0.0105)  # within the 21 mm opening: it went in
    assert local[1] > -0.0005, "the peg never passes through the bottom"


def _episode(backend, seed, steps, **kwargs):
    """One episode (to its end, or ``steps``) of random residual actions, some outside the Box."""
    env = DualArmEnv(task="insertion", jacobian="JR", gains="tuned", backend=backend, **kwargs)
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [(obs, 0.0, False, False, info)]
    for k in range(steps):
        action = rng.uniform(-1.3, 1.3, 6).astype(np.float32) if k % 2 else np.zeros(6, np.float32)
        out.append(env.step(action))
        if out[-1][2] or out[-1][3]:
            break
    env.close()
    return out


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_both_backends_agree_over_whole_episodes(seed):
    """On the nominal block, every step of the episode to its success (observations, rewards,
    flags, info)."""
    a, b = _episode("numpy", seed, 1250), _episode("native", seed, 1250)
    assert a[-1][2] and a[-1][4]["is_success"]
    _assert_same_rollout(a, b)


@pytest.mark.parametrize("seed", [3, 5, 6])
def test_both_backends_agree_through_the_search_s_first_seconds(seed):
    """With the spiral search on held-out block pose errors the peg slides on the block's top face
    for seconds; sliding contact amplifies the backends' rounding (the same equations, summed in
    another order). Measured here over held-out seeds 0-9: seeds 3, 5, 6, 7 and 9 agree to the
    tolerance of the other tests for the 300 steps (2.4 s); the others part from step 36 to 144
    (seed 8 first), and seed 0 is 3.3 apart in the observation by step 300 (before the clearance
    was a condition, seed 0 parted at step 55 and was 3.2 apart: it is the contact, not the
    condition)."""
    kwargs = {"trajectory": "spiral", "conditions": "insertion", "split": "heldout"}
    _assert_same_rollout(_episode("numpy", seed, 300, **kwargs), _episode("native", seed, 300, **kwargs))


def test_the_two_backends_end_the_same_episode_at_the_same_step():
    assert _to_the_end("numpy")[:2] == _to_the_end("native")[:2]


def test_the_block_s_pose_error_is_where_the_condition_puts_it_and_the_controller_is_not_told():
    nominal = DualArmEnv(task="insertion")
    nominal.reset(seed=3)
    mouth0 = _local(nominal, "hole_mouth", "left_ee")
    part = {
        name: tuple(CONDITION_PRESETS["insertion"].__getattribute__(name))
        for name in ("part_offset", "part_tilt")
    }
    moved = DualArmEnv(task="insertion", conditions=part, split="heldout")
    _, info = moved.reset(seed=3)
    dx, dz = info["conditions"]["part_offset"]
    tx, tz = info["conditions"]["part_tilt"]
    assert min(abs(dx), abs(dz)) > 0.0032  # the held-out split: the outer 20 % of +-4 mm
    mouth = _local(moved, "hole_mouth", "left_ee")
    # the block's frame has left_tool's orientation (the scene): the offset is along left_ee's x, z
    np.testing.assert_allclose(mouth - mouth0, [dx, 0.0, dz], atol=2e-5)
    axis = moved.data.site_xmat[moved.model.site("hole_mouth").id].reshape(3, 3)[:, 1]
    ref_y = moved.data.site_xmat[moved.model.site("left_ee").id].reshape(3, 3)[:, 1]
    assert math.degrees(math.acos(axis @ ref_y)) == pytest.approx(math.degrees(math.hypot(tx, tz)), abs=0.05)
    # the controller holds the relative pose it starts from: the same with and without the error
    np.testing.assert_allclose(moved.task_state.p_rel0, nominal.task_state.p_rel0, atol=1e-4)
    nominal.close()
    moved.close()


def test_the_part_conditions_need_a_task_that_holds_a_part():
    with pytest.raises(dualarm_gym.DualArmError, match="holds none"):
        DualArmEnv(task="table", conditions={"part_offset": (-0.001, 0.001)})


def test_insertion_metrics_from_a_log():
    log = np.zeros((5, len(LOG_COLUMNS)))
    log[:, 0] = np.arange(1, 6) * 0.008
    log[:, LOG_COLUMNS.index("contact_normal_force")] = [0.0, -3.0, -21.5, -15.0, 0.4]
    m = insertion_metrics(log, diverged=False, success=True, end_time=0.04)
    assert m == {"success": 1.0, "insert_time": 0.04, "peak_force": 21.5}
    m = insertion_metrics(log, diverged=False, success=False, end_time=10.0)
    assert m["success"] == 0.0 and math.isnan(m["insert_time"])
    assert all(math.isnan(v) for v in insertion_metrics(log, True, False, 0.1).values())


def test_the_wilson_interval():
    # values of the closed form, z = 1.96
    assert stats.wilson_ci(15, 30) == pytest.approx((0.5, 0.33153, 0.66847), abs=1e-4)
    rate, lo, hi = stats.wilson_ci(0, 30)
    assert rate == 0.0 and lo == 0.0 and hi == pytest.approx(0.11351, abs=1e-4)
    assert stats.wilson_ci(30, 30)[1] == pytest.approx(0.88649, abs=1e-4)
    with pytest.raises(dualarm_gym.DualArmError, match="successes"):
        stats.wilson_ci(31, 30)


def test_the_study_writes_its_table(tmp_path):
    """Two seeds of 1.5 s (the aligned case succeeds within it on the in-distribution split for
    some rows): every fixed row is in the table, with the paired J_R - J'_R lines, and a learned
    row against the best fixed row of the FRI robot, tared or not."""
    agent = tmp_path / "constant.json"
    kwargs = {"robot": "fri_tare", "gains": "tuned", "jacobian": "JR", "trajectory": "spiral"}
    agent.write_text(
        json.dumps({"env_id": insertion.ENV_ID, "env_kwargs": kwargs, "constant_action": [0.3] * 6})
    )
    report = insertion.run(tmp_path / "ins", seeds=(0, 1), duration=1.5, workers=1, progress=False,
                           splits=("indist",), agents=[("residual c", str(agent), kwargs)])  # fmt: skip
    assert len(report["rows"]) == len(insertion.ROBOTS) * len(insertion.SEARCHES) * 2 + 1
    assert {r["robot"] for r in report["rows"] if r["row"] == "fixed"} == {"ideal", "fri", "fri_tare"}
    text = (tmp_path / "ins" / "insertion.md").read_text()
    assert "split `indist`" in text and "J'_R + spiral search" in text and "| residual c |" in text
    for row in report["rows"]:
        assert row["episodes"] == 2 and 0.0 <= row["success"][0] <= 1.0
    (learned,) = report["learned"]
    rows = {r["name"]: r for r in report["rows"]}
    fixed = [r for r in report["rows"] if r["row"] == "fixed" and r["robot"] in ("fri", "fri_tare")]
    best = rows[learned["best_fixed"]]
    assert best["success"][0] == max(r["success"][0] for r in fixed)
    mine = next(r for r in report["rows"] if r["row"] == "residual c")
    assert learned["success"][0] == pytest.approx(mine["success"][0] - best["success"][0])
    assert learned["peak_force"][0] == pytest.approx(mine["peak_force"][0] - best["peak_force"][0])


def test_a_learned_row_s_paired_differences_by_hand():
    def eps(rows):
        return [{"success": s, "insert_time": t, "peak_force": f} for s, t, f in rows]

    a = eps([(1.0, 2.0, 30.0), (1.0, 4.0, 20.0), (0.0, math.nan, 40.0), (1.0, 1.0, 10.0)])
    b = eps([(1.0, 4.0, 20.0), (1.0, 8.0, 20.0), (1.0, 3.0, 20.0), (0.0, math.nan, 20.0)])
    got = insertion.paired_with(a, b)
    assert got["both_succeeded"] == 2 and got["time_ratio"][0] == pytest.approx(6.0 / 12.0)
    assert got["success"][0] == pytest.approx(0.0) and got["peak_force"][0] == pytest.approx(5.0)


def test_an_episode_records_its_success_and_the_time_it_took():
    """The evaluation's episode (the path ``dualarm-eval --insertion`` runs): the nominal block's
    insertion succeeds, at the time of its last step; the same env with the block 4 mm off and
    no search does not, and runs to the time limit."""
    from dualarm_gym.evaluation.runner import Contender, run_contender

    ok = run_contender(Contender("a", "a", "analytic", ENV_ID, {"gains": "tuned", "episode_seconds": 3.0}), 0)
    assert ok.success and ok.end_time == pytest.approx(ok.steps * 0.008) and ok.steps < 375
    off = {"gains": "tuned", "episode_seconds": 1.5, "conditions": {"part_offset": (0.004, 0.004)}}
    miss = run_contender(Contender("b", "b", "analytic", ENV_ID, off), 0)
    assert (
        not miss.success
        and miss.steps == round(1.5 * 125)
        and miss.end_time == pytest.approx(miss.steps * 0.008)
    )


def test_the_spiral_search_s_target_table():
    """From its start the spiral's radius grows as sqrt(pitch speed τ / π) across y_R (x and z of
    S2) and the desired force drops to force_scale of the task's; before it, the task's own."""
    task = tasks.TASKS["insertion"]
    params = dict(task.trajectory_params)
    spiral = dataclasses.replace(task, trajectory="spiral")
    env = DualArmEnv(task="insertion")
    env.reset(seed=0)
    t = np.array([0.5, params["start"] + 1.0, params["start"] + 4.0])
    table = spiral.target_table(env.task_state, t)
    shift = table[:, 0:3] - env.task_state.p_rel0
    radius = np.hypot(shift[:, 0], shift[:, 2])
    tau = np.maximum(t - params["start"], 0.0)
    np.testing.assert_allclose(radius, np.sqrt(params["pitch"] * params["speed"] * tau / np.pi), atol=1e-12)
    np.testing.assert_allclose(shift[:, 1], 0.0, atol=1e-15)
    force = table[:, 6]
    assert force[0] == pytest.approx(task.force * 0.5 / task.force_ramp)
    np.testing.assert_allclose(force[1:], params["force_scale"] * task.force)
    env.close()


SHIPPED = ["JR_fri_spiral_search", "JR_fri_spiral_search_force", "JR_fri_spiral_search_overforce",
           "JR_fri_spiral_search_cvar", "JR_fri_tare_spiral_search_cvar",
           "JR_fri_tare_spiral_search_cvar_of40"]  # fmt: skip


def _shipped(name: str) -> Path:
    return (
        Path(insertion.__file__).resolve().parents[2] / "agents" / "pretrained" / "insertion" / f"{name}.json"
    )


@pytest.mark.slow
def test_the_best_learned_row_inserts_held_out_blocks_the_best_fixed_row_misses():
    """Recorded (docs/insertion.md, scripts/insertion_diagnostic.py, on this machine): on held-out
    seeds 0, 13 and 28 (clearances of 0.78-0.80 mm) the tared J_R + spiral search never gets the
    peg more than 1.2 mm into the hole in the 10 s, and the shipped CVaR schedule on it inserts at
    3.3-3.5 s. Contact episodes round differently on other CPUs, so the check is on the count: the
    schedule inserts at least two, the fixed row at most one."""
    from dualarm_gym.agents import AnalyticAgent, load_constant
    from dualarm_gym.evaluation.runner import run_episode

    path = _shipped("JR_fri_tare_spiral_search_cvar")
    agent, _, _ = load_constant(path)
    kwargs = {**insertion.agent_kwargs(path), "conditions": "insertion", "split": "heldout"}
    fixed = {k: v for k, v in kwargs.items() if k not in ("reward", "reward_force", "reward_weights")}
    won = {"learned": 0, "fixed": 0}
    for seed in (0, 13, 28):
        for name, who, kw in (("learned", agent, kwargs), ("fixed", AnalyticAgent(6), fixed)):
            env = gym.make(ENV_ID, **kw)
            won[name] += run_episode(who, env, seed).success
            env.close()
    assert won["learned"] >= 2 and won["fixed"] <= 1, won


@pytest.mark.parametrize("name", SHIPPED)
def test_the_shipped_learned_rows_load_and_act(name):
    """Each shipped schedule is an agent of DualArmInsertion-v0 with the spiral search (what
    ``dualarm-eval --insertion --agent`` scores), acts inside the Box, is not the zero action, and
    has its card."""
    from dualarm_gym.agents import load_constant

    path = _shipped(name)
    agent, env_id, kwargs = load_constant(path)
    assert env_id == ENV_ID and kwargs["trajectory"] == "spiral" and kwargs["split"] == "train"
    assert insertion.agent_kwargs(path)["jacobian"] == "JR"
    env = gym.make(ENV_ID, **{**insertion.agent_kwargs(path), "conditions": "insertion", "split": "indist"})
    obs, _ = env.reset(seed=0)
    moved = False
    for _ in range(150):
        action, _ = agent.predict(obs, deterministic=True)
        assert env.action_space.contains(np.asarray(action, dtype=np.float32))
        moved |= bool(np.abs(action).max() > 0.05)
        obs, *_ = env.step(action)
    assert moved
    env.close()
    assert path.with_suffix(".md").is_file()


@pytest.mark.parametrize("backend", ["numpy", "native"])
def test_the_overforce_term_is_the_press_beyond_twice_the_task_s_force(backend):
    """``reward_weights={"overforce": w}``: each step's term is ``-w (max(0, P - 2|F|) / |F|)²`` of
    the pressing contact force ``P`` that ``info`` reports, and the reward is the sum of the terms;
    the learned schedule's hard first contact (docs/insertion.md) makes it nonzero."""
    from dualarm_gym.agents import load_constant

    path = Path(insertion.__file__).resolve().parents[2] / "agents" / "pretrained" / "insertion"
    agent, _, _ = load_constant(path / "JR_fri_spiral_search.json")
    kwargs = {
        **insertion.agent_kwargs(path / "JR_fri_spiral_search.json"),
        "reward_weights": {"overforce": 2.0},
    }
    env = gym.make(ENV_ID, backend=backend, conditions="insertion", split="heldout", **kwargs)
    obs, _ = env.reset(seed=3)
    force = abs(tasks.TASKS["insertion"].force)
    hit = False
    for _ in range(150):
        action, _ = agent.predict(obs, deterministic=True)
        obs, reward, *_, info = env.step(action)
        press = -info["contact_normal_force"]
        assert info["reward_overforce"] == pytest.approx(
            -2.0 * (max(0.0, press - 2 * force) / force) ** 2, rel=1e-12
        )
        hit |= info["reward_overforce"] < 0
        terms = [info[k] for k in info if k.startswith("reward_")]
        assert reward == pytest.approx(sum(terms), rel=1e-12, abs=1e-12)
    assert hit
    env.close()


@pytest.mark.parametrize(
    "extra", [["--heldout"], ["--ablation"], ["--robot", "panda"], ["--settle-seconds", "2"]]
)
def test_the_insertion_study_refuses_what_it_does_not_run(extra, capsys):
    from dualarm_gym.cli import evaluate

    with pytest.raises(SystemExit) as exc:
        evaluate.main(["--insertion", *extra])
    assert exc.value.code == 2 and "--insertion" in capsys.readouterr().err


# -- the clearance condition ---------------------------------------------------------------------


def _peg_contacts(env, across):
    """The geoms the peg touches when its end face is 10 mm above the hole's bottom, on a line
    parallel to the axis and ``across`` [m] from it along the bottom's x (raw MuJoCo, arms where
    the reset left them)."""
    m, d = env.model, env.data
    adr = m.jnt_qposadr[m.body_jntadr[m.body("peg").id]]
    hb = m.site("hole_bottom").id
    r_h, p_h = d.site_xmat[hb].reshape(3, 3), d.site_xpos[hb]
    r_p = np.column_stack([r_h[:, 0], np.cross(-r_h[:, 1], r_h[:, 0]), -r_h[:, 1]])  # z: into the hole
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, r_p.ravel())
    d.qpos[adr : adr + 3] = p_h + 0.010 * r_h[:, 1] + across * r_h[:, 0] - 0.03 * r_p[:, 2]
    d.qpos[adr + 3 : adr + 7] = quat
    mujoco.mj_forward(m, d)
    peg = m.geom("peg").id
    return {
        m.geom(c.geom2 if c.geom1 == peg else c.geom1).name
        for c in d.contact[: d.ncon]
        if peg in (c.geom1, c.geom2)
    }


@pytest.mark.parametrize("clearance", [0.0002, 0.0008])
def test_the_clearance_resizes_the_peg_as_mujoco_s_compiler_would(clearance):
    """The resized peg carries the radius, bounding sphere, box and bounding volume that MuJoCo's
    compiler gives a scene with that radius, and touches the hole's wall exactly when it is moved
    off the axis by more than the clearance."""
    env = DualArmEnv(task="insertion", conditions={"clearance": (clearance, clearance)})
    _, info = env.reset(seed=0)
    assert info["conditions"]["clearance"] == clearance
    spec = mujoco.MjSpec.from_file(str(dam_model.scene_path("insertion")))
    spec.geom("peg").size[0] = 0.0105 - clearance  # the hole's half width less the clearance
    truth = spec.compile()
    m, g, b = env.model, env.model.geom("peg").id, env.model.body("peg").id
    for field in ("geom_size", "geom_rbound", "geom_aabb"):
        np.testing.assert_allclose(getattr(m, field)[g], getattr(truth, field)[g], atol=1e-12, err_msg=field)
    node = m.body_bvhadr[b]
    np.testing.assert_allclose(m.bvh_aabb[node], truth.bvh_aabb[node], atol=1e-12)
    assert not {n for n in _peg_contacts(env, clearance - 5e-5) if n.startswith("hole_wall")}
    assert "hole_wall_1_low" in _peg_contacts(env, clearance + 5e-5)
    env.close()


def test_each_episode_draws_its_clearance_from_the_nominal_peg():
    env = DualArmEnv(task="insertion", conditions=CONDITION_PRESETS["insertion"], split="heldout")
    radii = []
    for seed in (0, 1, 2):
        _, info = env.reset(seed=seed)
        c = info["conditions"]["clearance"]
        assert 0.0002 <= c <= 0.00026 or 0.00074 <= c <= 0.0008  # the outer 20 % of 0.2-0.8 mm
        radii.append(env.model.geom_size[env.model.geom("peg").id, 0])
        assert radii[-1] == pytest.approx(0.0105 - c, abs=1e-15)
    assert len(set(radii)) == 3
    env.close()


def test_the_clearance_needs_a_task_with_a_round_peg_in_a_hole(monkeypatch):
    wide = {"clearance": (0.0002, 0.005)}
    with pytest.raises(dualarm_gym.DualArmError, match="declares no hole"):
        DualArmEnv(task="table", conditions=wide)
    insertion = tasks.TASKS["insertion"]
    monkeypatch.setitem(tasks.TASKS, "insertion", dataclasses.replace(insertion, tool_geom="hole_wall_1_low"))
    with pytest.raises(dualarm_gym.DualArmError, match="round tool geom.*mjGEOM_BOX"):
        DualArmEnv(task="insertion", conditions=wide)
    # an interference fit of 6 mm: the 10 mm peg would be 10 - 6 - 5 mm at the range's end
    monkeypatch.setitem(tasks.TASKS, "insertion", dataclasses.replace(insertion, clearance=-0.006))
    with pytest.raises(dualarm_gym.DualArmError, match="without a radius"):
        DualArmEnv(task="insertion", conditions=wide)


@pytest.mark.parametrize("kind", ["sphere", "capsule"])
def test_the_clearance_resizes_a_sphere_or_a_capsule_as_the_compiler_would(kind):
    """The other round geoms the condition takes: the scene's peg made a sphere or a capsule of
    the same size, resized by the env's own setter (``Randomizer.apply_model``) and compared with
    that scene compiled at the resized radius."""
    from dualarm_gym.conditions import Conditions, Randomizer
    from dualarm_gym.model import ArmIndices

    spec = mujoco.MjSpec.from_file(str(dam_model.scene_path("insertion")))
    spec.geom("peg").type = getattr(mujoco.mjtGeom, f"mjGEOM_{kind.upper()}")
    model = spec.compile()
    task = tasks.TASKS["insertion"]
    randomizer = Randomizer(
        model, ArmIndices(model, task.reference), task, Conditions(clearance=(2e-4, 8e-4)), None
    )
    randomizer.apply_model(model, {"clearance": 3e-4})
    spec.geom("peg").size[0] = 0.0105 - 3e-4
    truth = spec.compile()
    g, node = model.geom("peg").id, model.body_bvhadr[model.body("peg").id]
    for field in ("geom_size", "geom_rbound", "geom_aabb"):
        np.testing.assert_allclose(
            getattr(model, field)[g], getattr(truth, field)[g], atol=1e-12, err_msg=field
        )
    np.testing.assert_allclose(model.bvh_aabb[node], truth.bvh_aabb[node], atol=1e-12)
