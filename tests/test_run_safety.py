"""Nothing lost, nothing wrong in silence (issue 31, items 3 and 5), on the user's path: no job
deletes a run folder another holds, a crashed session is marked so, a full disk or a read-only
run folder is a named error, a resumed run keeps its best; the smaller inputs of the robot
registry, the vector env, ``dualarm-info`` and the F/T tare, each refused with a named error."""

from __future__ import annotations

import errno
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from dualarm_gym.agents import sweep, training  # noqa: E402
from dualarm_gym.errors import FolderInUse  # noqa: E402
from dualarm_gym.storage import atomic_write_json  # noqa: E402
from dualarm_gym.train import sweep as sweep_cli  # noqa: E402
from dualarm_gym.train import train as train_cli  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

# Another process holding a folder's lock (argv: folder, lock file, what) until its stdin closes:
# a live session, as far as every other job can tell (the kernel's flock is the only sign).
_HOLD = """
import sys
from pathlib import Path
from dualarm_gym.storage import folder_lock
with folder_lock(Path(sys.argv[1]), sys.argv[2], sys.argv[3]):
    print("held", flush=True)
    sys.stdin.read()
"""


class _Holder:
    def __init__(self, folder: Path, lock: str, what: str):
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _HOLD, str(folder), lock, what],
            cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert self.proc.stdout is not None and self.proc.stdout.readline() == "held\n"
        self.pid = self.proc.pid

    def crash(self) -> None:
        """Ends as a killed session does: no chance to record anything."""
        self.proc.kill()
        self.proc.wait(timeout=30)


@pytest.fixture
def holders():
    started: list[_Holder] = []
    yield lambda *args: started.append(_Holder(*args)) or started[-1]
    for h in started:
        if h.proc.poll() is None:
            h.crash()


def _cli_error(capsys, main, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def _sessions(run: Path) -> list[dict]:
    return json.loads((run / training.CONFIG_FILE).read_text())["sessions"]


def _files(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


# -- D11: no job deletes what another holds ----------------------------------------------------


def test_a_live_session_before_its_first_checkpoint_is_neither_deleted_nor_clobbered(
    tmp_path, tiny_hyperparams, holders, capsys
):
    """A trial folder that a live trainer holds, with its config and TensorBoard log but no
    checkpoint yet: a sweep's trial and a plain ``dualarm-train`` into it are refused, naming
    the trainer's pid, and touch nothing. Once the trainer is gone (killed: its session still
    says "running"), the next look marks the session "crashed", and the sweep cleans the folder
    and trains it."""
    [trial] = sweep.trials("DualArmTable-v0", tmp_path / "sweep", timesteps=256, hyperparams=tiny_hyperparams)
    run = trial.run_dir
    (run / "tb" / "PPO_1").mkdir(parents=True)
    (run / "tb" / "PPO_1" / "events.out.tfevents.1").write_bytes(b"live")
    (run / training.COMMAND_FILE).write_text("dualarm-train (the live one)\n")
    session = {"session": 1, "status": "running", "from_timesteps": 0, "started": "2024-05-01T12:00:00"}
    atomic_write_json(run / training.CONFIG_FILE, {**trial.config.to_dict(), "sessions": [session]})
    live = holders(run, training.RUN_LOCK_FILE, "training session")
    before = _files(run)

    with pytest.raises(FolderInUse, match=rf"in use by another training session \(pid {live.pid} "):
        sweep.run_trial(trial.config, run)
    argv = ["DualArmTable-v0", "--hyperparams", str(tiny_hyperparams), "--timesteps", "256",
            "--run-dir", str(run), "--no-progress"]  # fmt: skip
    err = _cli_error(capsys, train_cli.main, argv)
    assert f"in use by another training session (pid {live.pid} " in err, err
    assert _files(run) == before and live.proc.poll() is None

    live.crash()
    err = _cli_error(capsys, train_cli.main, argv)
    assert "already holds a run" in err and "crashed" in err and f"--resume {run}" in err, err
    assert [s["status"] for s in _sessions(run)] == ["crashed"]
    result = sweep.run_trial(trial.config, run)
    assert result["status"] == "done" and result["num_timesteps"] >= 256
    assert [s["status"] for s in _sessions(run)] == ["done"]
    assert not (run / "tb" / "PPO_1" / "events.out.tfevents.1").exists()


def test_a_second_sweep_on_a_root_in_use_is_refused_before_it_starts(
    tmp_path, tiny_hyperparams, holders, capsys, monkeypatch
):
    """Tune's state and sweep.json under a root are one sweep's: a second one on the same root
    is refused, naming the first's pid, before Ray or any trial starts."""
    root = tmp_path / "sweep"
    first = holders(root, sweep.SWEEP_LOCK_FILE, "sweep")
    started = []
    monkeypatch.setattr(sweep, "_sweep", lambda *a: started.append(a) or [])
    argv = ["DualArmTable-v0", "--seeds", "0", "--root", str(root), "--timesteps", "256",
            "--hyperparams", str(tiny_hyperparams), "--cpus-per-trial", "1"]  # fmt: skip
    err = _cli_error(capsys, sweep_cli.main, argv)
    assert f"in use by another sweep (pid {first.pid} " in err, err
    assert not started
    first.crash()
    assert sweep_cli.main(argv) == 0 and len(started) == 1  # a dead sweep holds nothing


# -- a full disk, a read-only run folder ---------------------------------------------------------


def _refuse_writes(monkeypatch, under: Path, code: int) -> None:
    """Every file or folder made below ``under`` fails as the system fails it with ``code``."""
    prefix = os.path.join(os.path.abspath(under), "")
    real_open, real_mkdir = os.open, os.mkdir

    def refused(path) -> bool:
        return os.path.join(os.path.abspath(os.fsdecode(path)), "").startswith(prefix)

    def fake_open(path, flags, *args, **kwargs):
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT) and refused(path):
            raise OSError(code, os.strerror(code), os.fsdecode(path))
        return real_open(path, flags, *args, **kwargs)

    def fake_mkdir(path, *args, **kwargs):
        if refused(path):
            raise OSError(code, os.strerror(code), os.fsdecode(path))
        return real_mkdir(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", fake_open)
    monkeypatch.setattr(os, "mkdir", fake_mkdir)


def test_a_full_disk_is_a_named_error_the_session_is_failed_and_resume_works(
    tmp_path, tiny_hyperparams, monkeypatch, capsys
):
    """The disk fills up at the first checkpoint: ``dualarm-train`` exits 2 naming the folder and
    the system's error (no OSError traceback), the session is recorded "failed", not "running",
    and ``--resume`` trains the run once there is space again."""
    run = tmp_path / "run"
    argv = ["DualArmTable-v0", "--hyperparams", str(tiny_hyperparams), "--timesteps", "512",
            "--run-dir", str(run), "--no-progress"]  # fmt: skip
    with monkeypatch.context() as m:
        _refuse_writes(m, run / "checkpoints", errno.ENOSPC)
        err = _cli_error(capsys, train_cli.main, argv)
    assert f"cannot write the run folder {str(run)!r}: No space left on device" in err, err
    assert f"--resume {run}" in err
    [failed] = _sessions(run)
    assert failed["status"].startswith("failed (OSError: [Errno 28]"), failed
    assert train_cli.main(["--resume", str(run), "--no-progress"]) == 0
    assert [s["status"] for s in _sessions(run)] == [failed["status"], "done"]
    assert training.checkpoint_dirs(run) and (run / "model.zip").is_file()


def test_a_read_only_run_dir_is_a_named_error(tmp_path, tiny_hyperparams, monkeypatch, capsys):
    shelf = tmp_path / "read_only"
    shelf.mkdir()
    _refuse_writes(monkeypatch, shelf, errno.EROFS)
    argv = ["DualArmTable-v0", "--hyperparams", str(tiny_hyperparams), "--timesteps", "256",
            "--run-dir", str(shelf / "run"), "--no-progress"]  # fmt: skip
    err = _cli_error(capsys, train_cli.main, argv)
    assert f"cannot write the run folder {str(shelf / 'run')!r}: Read-only file system" in err, err


# -- a resumed run keeps its best ----------------------------------------------------------------


def test_a_resumed_run_keeps_its_best_against_worse_evaluations(tmp_path, tiny_hyperparams, monkeypatch):
    """Evaluations score -12 then -10 (best/ replaced by the better), then, in the resumed
    session, -15 and -11: worse than the best so far, so best/ is the first session's."""
    import stable_baselines3.common.callbacks as callbacks

    scores = [-12.0, -10.0, -15.0, -11.0]
    calls = []

    def scripted(model, env, n_eval_episodes, **kwargs):
        calls.append(int(model.num_timesteps))
        score = scores[len(calls) - 1] if len(calls) <= len(scores) else -1e9
        return [score] * n_eval_episodes, [1] * n_eval_episodes

    monkeypatch.setattr(callbacks, "evaluate_policy", scripted)
    every = tmp_path / "ppo_eval.yml"
    every.write_text(tiny_hyperparams.read_text().replace("eval_every: 1000000", "eval_every: 128"))
    run = tmp_path / "run"
    argv = ["DualArmTable-v0", "--hyperparams", str(every), "--timesteps", "256", "--run-dir", str(run),
            "--no-progress"]  # fmt: skip
    assert train_cli.main(argv) == 0
    assert len(calls) == 2
    best = _files(run / "best")
    assert json.loads(best["agent.json"])["eval_mean_reward"] == -10.0
    assert train_cli.main(["--resume", str(run), "--timesteps", "512", "--no-progress"]) == 0
    assert len(calls) == 4  # both of the resumed session's evaluations ran
    assert _files(run / "best") == best


# -- register_robot: fields named, the robot immutable, its scene files fixed --------------------

ROBOTS_PAGE = ROOT / "docs" / "robots.md"
TOY_XML = ROOT / "docs" / "examples" / "toy_dual_arm.xml"


@pytest.fixture
def toy(monkeypatch):
    """The robots page's example up to its registration (its description and start poses), run
    from the checkout's root, with the registry restored afterwards."""
    from dualarm_gym import robots

    monkeypatch.setattr(robots, "ROBOTS", dict(robots.ROBOTS))
    monkeypatch.chdir(ROOT)
    code = ROBOTS_PAGE.read_text().split("## Bring your own dual-arm", 1)[1].split("```python\n", 1)[1]
    namespace: dict = {}
    exec(compile(code.split("robots.register_robot(", 1)[0], str(ROBOTS_PAGE), "exec"), namespace)  # noqa: S102
    return namespace


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"scenes": None}, r"robot 'toy_bad': scenes must be a mapping of scene name -> MJCF .* got None"),
        ({"scenes": {"table": 3}}, r"robot 'toy_bad': scenes\['table'\] must be the path of an MJCF file"),
        ({"start_poses": ["table"]}, r"robot 'toy_bad': start_poses must be a mapping of task .* \(list\)"),
        ({"start_poses": {"table": {"left": "0 0 0 0 0 0"}}},
         r"start_poses\['table'\] must be a mapping with the keys \['left', 'right'\].*got \['left'\]"),
        ({"start_poses": {"table": {"left": "0 0 0 0 0 0", "right": (0.0,) * 6}}},
         r"robot 'toy_bad': start_poses\['table'\]\['left'\] must be a sequence of finite joint .*\(str\)"),
        ({"start_poses": {"table": {"left": (0.0, "0.1", 0, 0, 0, 0), "right": (0.0,) * 6}}},
         r"start_poses\['table'\]\['left'\] must be .*; it holds '0.1' \(str\)"),
        ({"description": "arm_a"}, r"robot 'toy_bad': description must be a DualArmDescription .* got str"),
    ],
    ids=["scenes None", "scene a number", "poses a list", "a side missing", "pose a string", "angle a string",
         "description a string"],
)  # fmt: skip
def test_a_robot_of_wrong_fields_names_the_robot_the_field_and_what_is_allowed(toy, fields, match):
    from dualarm_gym import robots
    from dualarm_gym.errors import ConfigError

    given = {"scenes": {"table": toy["xml"]}, "start_poses": {"table": toy["start"]},
             "description": toy["pair"], **fields}  # fmt: skip
    with pytest.raises(ConfigError, match=match):
        robots.register_robot(robots.DualArmRobot("toy_bad", **given))


def test_a_registered_robot_does_not_change_after_its_checks(toy, tmp_path, monkeypatch):
    """What register_robot checked is what runs: editing the poses given (an array) changes
    nothing, the robot's own poses refuse a change, and its relative scene path stays the file it
    named at registration after an ``os.chdir`` to a folder with another file of that name."""
    import gymnasium as gym
    import numpy as np

    from dualarm_gym import robots
    from dualarm_gym.errors import ConfigError

    left = np.array(toy["start"]["left"])
    robot = robots.DualArmRobot(
        "toy_frozen", scenes={"table": "docs/examples/toy_dual_arm.xml"},
        start_poses={"table": {"left": left, "right": toy["start"]["right"]}}, description=toy["pair"],
    )  # fmt: skip
    robots.register_robot(robot)
    first = gym.make("DualArmTable-v0", robot_model="toy_frozen", episode_seconds=0.1).reset(seed=0)[0]
    left += 0.3  # the caller's array, edited after registering
    with pytest.raises(ConfigError, match=r"robot 'toy_frozen': start_poses\['table'\] cannot change"):
        robot.start_poses["table"]["left"] = tuple(left)  # type: ignore[index]
    with pytest.raises(ConfigError, match=r"robot 'toy_frozen': scenes cannot change"):
        robot.scenes["table"] = "elsewhere.xml"  # type: ignore[index]
    heavy = tmp_path / "docs" / "examples" / "toy_dual_arm.xml"
    heavy.parent.mkdir(parents=True)
    heavy.write_text(TOY_XML.read_text().replace('mass="3"', 'mass="9"'))
    monkeypatch.chdir(tmp_path)
    env = gym.make("DualArmTable-v0", robot_model="toy_frozen", episode_seconds=0.1)
    np.testing.assert_array_equal(env.reset(seed=0)[0], first)
    own = __import__("mujoco").MjModel.from_xml_path(str(TOY_XML))
    assert env.unwrapped.model.body_mass.sum() == pytest.approx(own.body_mass.sum())
    assert robot.scenes["table"] == str(TOY_XML)


def test_a_robot_whose_tip_starts_inside_its_surface_is_refused(toy):
    from dualarm_gym import robots
    from dualarm_gym.errors import ConfigError

    model, xml = toy["model"], toy["xml"]
    position, rotation = toy["tool_pose"]
    inside = robots.solve_start_pose(
        model, "right", position - [0, 0, 0.003], rotation, toy["start"]["right"]
    )
    poses = {"table": {"left": toy["start"]["left"], "right": inside}}
    with pytest.raises(
        ConfigError, match=r"right arm's tip 2\.\d\d mm inside geom 'table_top'; it must start off"
    ):
        robots.register_robot(robots.DualArmRobot("toy_inside", {"table": xml}, poses, toy["pair"]))


def test_solve_start_pose_refuses_a_matrix_that_is_no_rotation(toy):
    import numpy as np

    from dualarm_gym import robots
    from dualarm_gym.errors import ConfigError

    position, rotation = toy["tool_pose"]
    q0 = toy["start"]["right"]
    with pytest.raises(
        ConfigError, match=r"no rotation matrix: max \|RᵀR - I\| = 0, det R = -1;.*reflection"
    ):
        robots.solve_start_pose(toy["model"], "right", position, rotation @ np.diag([1.0, 1.0, -1.0]), q0)
    with pytest.raises(ConfigError, match=r"no rotation matrix: max \|RᵀR - I\| = 0\.0201"):
        robots.solve_start_pose(toy["model"], "right", position, 1.01 * rotation, q0)
    with pytest.raises(ConfigError, match=r"finite \(3, 3\) rotation matrix, got shape \(3,\)"):
        robots.solve_start_pose(toy["model"], "right", position, np.ones(3), q0)
    q = robots.solve_start_pose(toy["model"], "right", position, rotation, q0)
    np.testing.assert_allclose(q, q0, atol=1e-6)


# -- the vector env's num_envs, dualarm-info's scene, the F/T tare --------------------------------


def test_make_vec_takes_a_numpy_integer_and_refuses_bools_and_floats():
    import gymnasium as gym
    import numpy as np

    from dualarm_gym.errors import ConfigError

    vec = gym.make_vec("DualArmTable-v0", num_envs=np.int64(2), episode_seconds=0.1)
    assert vec.num_envs == 2 and type(vec.num_envs) is int and vec.reset(seed=0)[0].shape[0] == 2
    vec.close()
    for bad in (True, np.bool_(True), 2.0, np.float64(2.0)):
        with pytest.raises(
            ConfigError, match=rf"num_envs must be an integer >= 1 .* got {re.escape(repr(bad))} "
        ):
            gym.make_vec("DualArmTable-v0", num_envs=bad)


def test_dualarm_info_of_a_pair_in_a_scene_it_cannot_stand_in_is_a_clear_error():
    proc = subprocess.run(
        [sys.executable, "-m", "dualarm_gym.cli.info", "--robot", "panda", "--scene", "mobile_table"],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert "scene 'mobile_table'" in proc.stderr
    assert "can stand in: ['cabinet', 'insertion', 'table']" in proc.stderr


def _pressed_table(depth: float):
    """The table task with the tool's start ``depth`` [m] inside the table top (a user's task)."""
    import dataclasses

    import mujoco
    import numpy as np

    from dualarm_gym import robots, tasks
    from dualarm_gym.model import arm_index, load_model

    task = tasks.get_task("table")
    model = load_model(task.scene)
    data = mujoco.MjData(model)
    task.initialize_episode(model, data)
    tool = arm_index(model, task.tool)
    ends = np.zeros(6)
    gap = mujoco.mj_geomDistance(model, data, tool.tip_geom, model.geom(task.surfaces[0]).id, 0.05, ends)
    towards = (ends[3:] - ends[:3]) / np.linalg.norm(ends[3:] - ends[:3])
    target = data.site_xpos[tool.ee_site] + (gap + depth) * towards
    rotation = data.site_xmat[tool.ee_site].reshape(3, 3)
    q = robots.solve_start_pose(model, task.tool, target, rotation, np.array(task.q_tool))
    return dataclasses.replace(task, name="table_pressed", env_id=None, q_tool=tuple(q))


def test_a_tare_that_would_start_in_contact_is_refused_at_reset(monkeypatch):
    """A task whose tool starts 2 mm inside the table: with the tare the reset is a named error
    (the tare would take the contact force for the sensor's offset), without one it runs."""
    from dualarm_gym import tasks
    from dualarm_gym.envs import DualArmEnv
    from dualarm_gym.errors import ConfigError

    task = _pressed_table(0.002)
    monkeypatch.setitem(tasks.TASKS, task.name, task)
    with pytest.raises(
        ConfigError, match=r"F/T tare \(robot.ft_tare_seconds=0.048 s\) would start with the right arm's "
        r"tip in contact with geom 'table_top' \(2\.\d\d mm deep\).*ft_tare_seconds=0",
    ):  # fmt: skip
        DualArmEnv(task=task.name, robot="fri_tare", episode_seconds=0.1).reset(seed=0)
    DualArmEnv(task=task.name, robot="fri", episode_seconds=0.1).reset(seed=0)


@pytest.mark.parametrize("backend", ["native", "numpy"])
def test_a_tare_window_that_contact_overlaps_is_refused_when_it_does(backend):
    """The issue's 2 s tare: the stylus reaches the table inside the window, and the step that ends
    in contact is a named error (the tare would take the contact force for the sensor's bias),
    on one env and on the batched env; the shipped 48 ms tare runs its episode."""
    import gymnasium as gym

    from dualarm_gym.errors import ConfigError

    env = gym.make("DualArmTable-v0", robot={"ft_tare_seconds": 2.0}, episode_seconds=3.0, backend=backend)
    env.reset(seed=0)
    with pytest.raises(ConfigError, match=r"ft_tare_seconds=2.0 s\) overlaps contact: the stylus touched"):
        for _ in range(375):
            env.step(np.zeros(6, np.float32))
    ok = gym.make("DualArmTable-v0", robot="fri_tare", episode_seconds=1.0, backend=backend)
    ok.reset(seed=0)
    for _ in range(125):
        ok.step(np.zeros(6, np.float32))
    if backend == "native":
        venv = gym.make_vec(
            "DualArmTable-v0", num_envs=2, robot={"ft_tare_seconds": 2.0}, episode_seconds=3.0
        )
        venv.reset(seed=0)
        with pytest.raises(ConfigError, match=r"the stylus of envs \[0, 1\] touched"):
            for _ in range(375):
                venv.step(np.zeros((2, 6)))
