"""Results keyed by what made them (issue 31): every input of an episode is in its fingerprint (the
model files a scene loads, a user's MJCF among them; an agent's files by content, read once),
rows are agents' contents, not their folders' names, summaries say what they summarise, every
damaged or mismatched agent file and every conflicting option is refused before any episode."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from dualarm_gym import agents, envs_assets, robots
from dualarm_gym.agents import AnalyticAgent
from dualarm_gym.cli import evaluate as cli
from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation import runner, store
from dualarm_gym.experiments import agents as agent_comparison
from dualarm_gym.experiments import comparison

ROOT = Path(__file__).resolve().parent.parent
PRETRAINED = ROOT / "agents" / "pretrained"
TOY = ROOT / "docs" / "examples" / "toy_dual_arm.xml"
CASE = ["--tasks", "table", "--jacobians", "JR", "--rates", "250", "--gains", "paper", "--seeds", "1",
        "--episode-seconds", "1.2", "--workers", "1"]  # fmt: skip
ENV = {"jacobian": "JR", "control_hz": 250, "gains": "paper", "episode_seconds": 1.2}


def _refused(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    assert exit_.value.code == 2
    return capsys.readouterr().err


def _constant(path: Path, action: float, **env) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"env_id": "DualArmTable-v0", "env_kwargs": {**ENV, **env}, "constant_action": [action] * 6}
    path.write_text(json.dumps(doc))
    return path


def _stamps(out: Path) -> dict[str, str]:
    """Each episode file's recorded fingerprint."""
    found = {}
    for p in sorted((out / "episodes").glob("*.npz")):
        with np.load(p) as z:
            found[p.name] = str(z["fingerprint"])
    return found


# -- D9: rows are agents' contents, not their folders' names ------------------------------------


def test_two_agents_in_folders_of_one_name_are_two_rows_each_scored_on_its_own_episodes(tmp_path):
    """``a/best.json`` and ``h/best.json``: two labels, and each comparison's reduction is the one
    of its own row's episodes (the bug: both used the second agent's)."""
    paths = [_constant(tmp_path / "a" / "best.json", 0.3), _constant(tmp_path / "h" / "best.json", -0.4)]
    report = agent_comparison.evaluate_agents(
        tmp_path / "out", paths, seeds=(0, 1), workers=1, n_resamples=200, progress=False
    )
    rows = {a["label"]: a for a in report["agents"]}
    assert list(rows) == ["analytic JR", "analytic JR_prime", "residual JR (a/best.json)",
                          "residual JR (h/best.json)"]  # fmt: skip
    base = np.array([e["force_rmse"] for e in rows["analytic JR"]["episodes"]])
    mine = {label: np.array([e["force_rmse"] for e in rows[label]["episodes"]]) for label in list(rows)[2:]}
    assert not np.allclose(*mine.values())  # two policies, two outcomes
    for c in report["comparisons"]:
        expected = 1.0 - mine[c["agent"]].mean() / base.mean()
        assert c["force_rmse_reduction"]["estimate"] == pytest.approx(expected, abs=1e-12), c["agent"]


def test_one_agent_given_twice_is_one_row(tmp_path, capsys):
    """The same folder twice, and a copy of it elsewhere (the same files): one row."""
    copy = tmp_path / "copy" / "table_JR"
    shutil.copytree(PRETRAINED / "table_JR", copy)
    (group,) = agent_comparison.agent_contenders([PRETRAINED / "table_JR", PRETRAINED / "table_JR", copy])
    assert [c.kind for c in group] == ["analytic", "analytic", "residual"]
    out = tmp_path / "out"
    argv = ["--agent", str(copy), "--agent", str(copy), "--seeds", "1", "--episode-seconds", "1.2",
            "--workers", "1", "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    report = json.loads((out / "report.json").read_text())
    assert [a["kind"] for a in report["agents"]] == ["analytic", "analytic", "residual"]
    assert len(report["comparisons"]) == 1


# -- D13: the fingerprint covers every model file a scene loads -----------------------------------


def test_every_file_under_envs_assets_is_in_the_fingerprint_and_an_arm_models_edit_changes_it(
    tmp_path, monkeypatch
):
    """The arm models under ``envs_assets/robots/`` (and their meshes) are model files too:
    editing a joint's damping in a copy of the package's assets changes every fingerprint."""
    assets = Path(envs_assets.__file__).resolve().parent
    wanted = {f.resolve() for f in assets.rglob("*") if f.is_file() and "__pycache__" not in f.parts}
    assert assets / "robots" / "panda" / "arm.xml" in wanted
    assert any(f.suffix.lower() == ".stl" and "ur5e" in f.parts for f in wanted)  # the meshes too
    assert wanted <= {f.resolve() for f in store._code_files()}
    copy = tmp_path / "envs_assets"
    shutil.copytree(assets, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(envs_assets, "__file__", str(copy / "__init__.py"))
    before = store.fingerprint("settings")
    arm = copy / "robots" / "panda" / "arm.xml"
    text = arm.read_text()
    assert text.count('damping="0.1"') >= 1
    arm.write_text(text.replace('damping="0.1"', 'damping="0.2"', 1))
    assert store.fingerprint("settings") != before
    mesh = next((copy / "robots" / "panda" / "meshes").iterdir())
    edited = store.fingerprint("settings")
    mesh.write_bytes(mesh.read_bytes() + b"\0")
    assert store.fingerprint("settings") != edited


def _own_robot(folder: Path, monkeypatch) -> str:
    """The docs' toy dual-arm as a user's robot in ``folder``, its joint defaults (damping among
    them) in a file of their own that the scene includes; registered for this test only."""
    from dualarm_gym.description import ArmDescription, DualArmDescription

    text = TOY.read_text()
    defaults = re.search(r"  <default>.*?</default>\n", text, re.S)
    assert defaults is not None and 'damping="0.5"' in defaults.group(0)
    (folder / "parts").mkdir(parents=True)
    (folder / "parts" / "defaults.xml").write_text(f"<mujoco>\n{defaults.group(0)}</mujoco>\n")
    scene = folder / "scene.xml"
    scene.write_text(text.replace(defaults.group(0), '  <include file="parts/defaults.xml"/>\n'))
    joints = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")

    def arm(name: str) -> ArmDescription:
        return ArmDescription(
            joints=tuple(f"{name}_{j}" for j in joints), actuators=tuple(f"{name}_m{i}" for i in range(1, 7)),
            base_body=f"{name}_base", ee_site=f"{name}_tcp", ft_site=f"{name}_ft",
            force_sensor=f"{name}_ft_force", torque_sensor=f"{name}_ft_torque", tool_body=f"{name}_tool",
            tip_geom=f"{name}_tip",
        )  # fmt: skip

    import mujoco

    from dualarm_gym import description

    pair = DualArmDescription(left=arm("arm_a"), right=arm("arm_b"))
    model = mujoco.MjModel.from_xml_path(str(scene))
    description.register(model, pair)
    reference = np.array([-0.15, 0.5, 1.0]), np.array([[-1.0, 0, 0], [0, 0, 1], [0, 1, 0]]).T
    tool = np.array([0.15, 0.5, 0.75 + 0.015 + 0.001]), np.diag([1.0, -1.0, -1.0])
    start = {
        "left": robots.solve_start_pose(model, "left", *reference, [0.8, 0.3, 2.4, -1.1, -0.8, 1.6]),
        "right": robots.solve_start_pose(model, "right", *tool, [2.0, 0.7, 1.9, 0.6, 0.0, -1.2]),
    }
    monkeypatch.setattr(robots, "ROBOTS", dict(robots.ROBOTS))
    robots.register_robot(robots.DualArmRobot("keys_toy", {"table": str(scene)}, {"table": start}, pair))
    return "keys_toy"


def test_an_edit_of_a_file_a_users_scene_includes_recomputes_its_episodes(tmp_path, monkeypatch, capsys):
    """A user's robot whose scene includes a file of joint defaults: edit a damping there and
    rerun into the same ``--out``: the episodes are computed again, and the numbers move."""
    name = _own_robot(tmp_path / "robot", monkeypatch)
    out = tmp_path / "out"
    argv = [*CASE, "--robot", name, "--out", str(out)]
    argv[argv.index("paper")] = "tuned"  # the toy's gains
    assert cli.main(argv) == 0
    first, numbers = _stamps(out), json.loads((out / "summary.json").read_text())["cases"]
    assert first
    defaults = tmp_path / "robot" / "parts" / "defaults.xml"
    defaults.write_text(defaults.read_text().replace('damping="0.5"', 'damping="5"'))
    assert cli.main(argv) == 0
    again = _stamps(out)
    assert again.keys() == first.keys() and all(again[k] != first[k] for k in first)
    cases = json.loads((out / "summary.json").read_text())["cases"]
    assert cases[0]["err_x"] != numbers[0]["err_x"]


# -- D14: an agent's files by content, read once -------------------------------------------------


def test_a_policy_retrained_into_the_same_folder_gets_its_episodes_recomputed(tmp_path):
    """Only the content changes (the file names and the folder stay): its fingerprint changes."""
    folder = tmp_path / "best"
    shutil.copytree(PRETRAINED / "table_JR", folder)
    out = tmp_path / "out"
    kwargs = dict(seeds=(1000,), episode_seconds=1.2, workers=1, n_resamples=100, progress=False)
    first = agent_comparison.evaluate_agents(out, [folder], **kwargs)
    shutil.copyfile(PRETRAINED / "table_JR_prime" / "model.zip", folder / "model.zip")  # "retrained"
    again = agent_comparison.evaluate_agents(out, [folder], **kwargs)
    old, new = first["agents"][2], again["agents"][2]
    assert old["agent_sha256"] != new["agent_sha256"] and old["fingerprint"] != new["fingerprint"]
    assert old["episodes"] != new["episodes"]
    assert [a["episodes"] for a in first["agents"][:2]] == [a["episodes"] for a in again["agents"][:2]]


def test_an_agent_replaced_while_it_is_evaluated_is_scored_whole_on_what_was_read(tmp_path, monkeypatch):
    """As training replaces ``best/`` (delete, then rename) after the agent's first episode: every
    seed of its row is the policy read at the start, as a clean evaluation of it gives them."""
    folder = tmp_path / "best"
    shutil.copytree(PRETRAINED / "table_JR", folder)
    kwargs = dict(seeds=(1000, 1001), episode_seconds=1.2, workers=1, n_resamples=100, progress=False)
    clean = agent_comparison.evaluate_agents(tmp_path / "clean", [PRETRAINED / "table_JR"], **kwargs)
    episode = runner.run_episode
    calls = []

    def run_then_replace(agent, env, seed, **kw):
        result = episode(agent, env, seed, **kw)
        calls.append(seed)
        if len(calls) == 1 + 2 * len(kwargs["seeds"]):  # the residual row's first episode
            shutil.rmtree(folder)
            shutil.copytree(PRETRAINED / "table_JR_prime", tmp_path / "new")
            (tmp_path / "new" / "agent.json").write_bytes(
                (PRETRAINED / "table_JR" / "agent.json").read_bytes()
            )
            (tmp_path / "new").rename(folder)
        return result

    monkeypatch.setattr(runner, "run_episode", run_then_replace)
    with pytest.warns(RuntimeWarning, match="changed while it was evaluated"):
        report = agent_comparison.evaluate_agents(tmp_path / "out", [folder], **kwargs)
    assert len(calls) == 3 * len(kwargs["seeds"])
    assert report["agents"][2]["episodes"] == clean["agents"][2]["episodes"]
    assert report["agents"][2]["agent_sha256"] == clean["agents"][2]["agent_sha256"]


# -- D10: summaries that say what they summarise ------------------------------------------------


def test_a_rerun_of_other_settings_removes_the_old_summaries_before_it_starts(tmp_path, monkeypatch, capsys):
    """Every summary records its settings' key (config.json's); a rerun of another duration,
    interrupted, leaves no summary that disagrees with its config.json."""
    out = tmp_path / "out"
    assert cli.main([*CASE, "--out", str(out)]) == 0
    config = json.loads((out / "config.json").read_text())
    saved = json.loads((out / "summary.json").read_text())
    assert saved["settings"]["key"] == config["key"] and saved["settings"]["duration"] == 1.2
    assert saved["fingerprints"] == config["fingerprints"]
    assert f"Key {config['key']}" in (out / "summary.md").read_text()
    assert config["key"] in (out / "summary.csv").read_text()

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run_contender", interrupted)
    capsys.readouterr()
    argv = [*CASE, "--out", str(out)]
    argv[argv.index("1.2")] = "1.6"
    assert cli.main(argv) == 130
    assert "duration" in capsys.readouterr().err
    assert json.loads((out / "config.json").read_text())["duration"] == 1.6
    left = sorted(p.name for p in out.iterdir() if p.name.startswith(("summary", "comparison", "fig_")))
    assert left == []
    monkeypatch.undo()
    assert cli.main(argv) == 0  # and the run of 1.6 s writes its own, of its key
    config = json.loads((out / "config.json").read_text())
    assert json.loads((out / "summary.json").read_text())["settings"]["key"] == config["key"]


def test_an_agent_report_records_its_settings_and_a_rerun_of_others_replaces_it(tmp_path, monkeypatch):
    path = _constant(tmp_path / "c.json", 0.2)
    out = tmp_path / "out"
    kwargs = dict(workers=1, n_resamples=100, progress=False)
    report = agent_comparison.evaluate_agents(out, [path], seeds=(0,), **kwargs)
    config = json.loads((out / "config.json").read_text())
    assert report["run"]["key"] == config["key"] and f"Key {config['key']}" in (out / "table.md").read_text()
    assert json.loads((out / "report.json").read_text())["run"]["seeds"] == [0]

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run_contender", interrupted)
    with pytest.raises(KeyboardInterrupt):
        agent_comparison.evaluate_agents(out, [path], seeds=(0, 1), **kwargs)
    assert not any((out / n).exists() for n in ("report.json", "table.md", "summary.csv", "metrics.png"))


# -- D12 and the robot: a damaged or mismatched agent is refused at load ---------------------------


@pytest.fixture
def student(tmp_path) -> Path:
    folder = tmp_path / "student"
    shutil.copytree(PRETRAINED / "heldout" / "table_JR_best_rma", folder)
    return folder


@pytest.mark.parametrize("damage", ["empty", "truncated"])
def test_a_damaged_students_module_is_named_at_load(student, damage):
    module = student / "adaptation.pt"
    data = module.read_bytes()
    module.write_bytes(b"" if damage == "empty" else data[: len(data) // 2])
    with pytest.raises(agents.DamagedAgent, match=rf"adaptation\.pt.*{damage}"):
        agents.load(student)


def test_a_damaged_agent_is_refused_before_any_episode(student, tmp_path, capsys):
    (student / "adaptation.pt").write_bytes(b"")
    out = tmp_path / "out"
    err = _refused(["--agent", str(student), "--seeds", "2", "--workers", "1", "--out", str(out)], capsys)
    assert "adaptation.pt" in err and "empty" in err, err
    assert not list(out.glob("episodes/*.npz"))
    (student / "adaptation.pt").write_bytes(
        (PRETRAINED / "heldout" / "table_JR_best_rma" / "adaptation.pt").read_bytes()
    )
    (student / "agent.json").write_text("{not json")
    with pytest.raises(agents.DamagedAgent, match=r"agent\.json"):
        agents.load(student)


def test_a_policy_of_one_robot_refuses_another_robots_env():
    """The Panda pair's policy and the LWR env: both observations have 50 entries."""
    policy = agents.load(PRETRAINED / "panda_table_JR")
    lwr = gym.make("DualArmTable-v0", episode_seconds=0.1)
    assert lwr.observation_space.shape == policy.model.observation_space.shape
    with pytest.raises(agents.AgentMismatch, match=r"'panda'.*'lwr'"):
        runner.run_episode(policy, lwr, 0)
    panda = gym.make("DualArmTable-v0", robot_model="panda", episode_seconds=0.1)
    assert runner.run_episode(policy, panda, 0).steps > 0
    # and a table that would run it on the LWR pair is refused before any episode
    c = runner.Contender("x", "x", "residual", "DualArmTable-v0", {"episode_seconds": 0.1},
                         str(PRETRAINED / "panda_table_JR"))  # fmt: skip
    with pytest.raises(agents.AgentMismatch, match=r"'panda'.*'lwr'"):
        runner.check_contenders([c], [0])


# -- D8: conflicting or repeated options, refused up front ----------------------------------------


@pytest.mark.parametrize(
    ("option", "values"),
    [("--rates", ["250", "250"]), ("--tasks", ["table", "table"]), ("--gains", ["paper", "paper"]),
     ("--robot", ["lwr", "lwr"]), ("--jacobians", ["JR", "JR"])],
)  # fmt: skip
def test_a_value_repeated_in_an_option_is_refused_up_front(tmp_path, capsys, option, values):
    out = tmp_path / "out"
    argv = [*CASE, "--out", str(out)]
    at = argv.index(option) if option in argv else len(argv)
    if option in argv:
        del argv[at : at + 2]
    err = _refused([*argv[:at], option, *values, *argv[at:]], capsys)
    assert option in err and values[0] in err and "twice" in err, err
    assert not out.exists()
    with pytest.raises(DualArmError, match="rates gives 125 twice"):
        comparison.evaluate(tmp_path / "api", rates=(125, 125), seeds=(0,), duration=1.2, progress=False)


def test_a_seed_beyond_what_an_episode_file_records_is_refused_up_front(tmp_path, capsys):
    out = tmp_path / "out"
    err = _refused([*CASE, "--seed-start", str(2**63 - 1), "--seeds", "2", "--out", str(out)], capsys)
    assert "--seed-start" in err and str(2**63 - 1) in err and "from 0 to" in err, err
    assert not out.exists()


def test_heldout_seeds_its_oracle_was_not_searched_on_are_refused_up_front(tmp_path, capsys):
    out = tmp_path / "out"
    err = _refused(
        ["--heldout", "--seed-start", "5", "--seeds", "2", "--tasks", "table", "--out", str(out)], capsys
    )
    assert "--seed-start 5" in err and "1000..1029" in err, err
    assert not out.exists()


def test_training_refuses_a_jacobian_given_twice_differently(tmp_path, capsys, monkeypatch):
    from dualarm_gym.agents import training
    from dualarm_gym.train import train as train_cli

    def never(*args, **kwargs):
        raise AssertionError("training started")

    monkeypatch.setattr(training, "train", never)
    with pytest.raises(SystemExit) as exit_:
        train_cli.main(["DualArmTable-v0", "--jacobian", "JR", "--env-kwargs", '{"jacobian": "JR_prime"}',
                        "--run-dir", str(tmp_path / "run")])  # fmt: skip
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "--jacobian" in err and "'JR'" in err and "'JR_prime'" in err, err


# -- the regression guard: a --robot row runs the pair it names ------------------------------------


def test_a_robot_row_runs_that_robots_model(tmp_path):
    """``dualarm-eval --robot panda``: its stored episode is the Panda pair's, step for step (a
    row that ran the LWR pair under the Panda's label would hold the LWR's episode)."""
    out = tmp_path / "out"
    assert cli.main([*CASE, "--robot", "panda", "--out", str(out)]) == 0
    (path,) = (out / "episodes").glob("panda_table_*.npz")
    stored = store.read_episode(path)["log"]
    logs = {}
    for robot in ("panda", "lwr"):
        env = gym.make("DualArmTable-v0", robot_model=robot, **ENV)
        logs[robot] = runner.run_episode(AnalyticAgent(), env, 0).log
        env.close()
    np.testing.assert_array_equal(stored, logs["panda"])
    assert logs["panda"].shape != logs["lwr"].shape or not np.allclose(logs["panda"], logs["lwr"])
