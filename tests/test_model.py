"""The compiled model: names, limits, masses, actuators, sensors; the wheel ships the assets."""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import mujoco
import numpy as np
import pytest

from dualarm_gym import load_model
from dualarm_gym.tasks import SCENES

ROOT = Path(__file__).resolve().parents[1]
LIMITS_DEG = [170, 120, 170, 120, 170, 120, 170]
TORQUES = [176, 176, 100, 100, 100, 38, 38]
VEL_DEG = [110, 110, 128, 128, 204, 184, 184]
MASSES = [4.0, 4.0, 3.0, 2.7, 1.7, 1.8, 0.3]
AXES = [(0, 0, 1), (0, -1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1), (0, -1, 0), (0, 0, 1)]


@pytest.mark.parametrize("scene", sorted(set(SCENES.values())))
def test_scenes_compile_with_the_named_elements(scene):
    model = load_model(scene)
    for side in ("left", "right"):
        model.body(f"{side}_base")
        model.site(f"{side}_ee")
        model.site(f"{side}_ft")
        for i in range(1, 8):
            model.joint(f"{side}_j{i}")


@pytest.mark.parametrize("side", ["left", "right"])
def test_arm_limits_masses_axes(side):
    model = load_model("table")
    for i in range(7):
        jnt = model.joint(f"{side}_j{i + 1}")
        assert jnt.limited[0]
        np.testing.assert_allclose(jnt.range, np.deg2rad([-LIMITS_DEG[i], LIMITS_DEG[i]]), atol=1e-12)
        np.testing.assert_allclose(jnt.axis, AXES[i])
        assert model.dof_damping[jnt.dofadr[0]] > 0 and model.dof_armature[jnt.dofadr[0]] > 0
        assert model.body_mass[jnt.bodyid[0]] == pytest.approx(MASSES[i])
        act = model.actuator(f"{side}_a{i + 1}")
        assert act.trnid[0] == jnt.id
        np.testing.assert_allclose(act.ctrlrange, [-TORQUES[i], TORQUES[i]])
    vel = model.numeric("lwr_velocity_limits_deg").data
    np.testing.assert_allclose(vel, VEL_DEG)


def test_chain_offsets_sum_to_dh():
    """d1 = 0.3105, d3 = 0.40, d5 = 0.39, d7 = 0.078 along the straight arm at q = 0."""
    model = load_model("table")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    base = data.body("left_base")
    r = base.xmat.reshape(3, 3)

    def along(name):
        return (r.T @ (data.body(name).xpos - base.xpos))[2]

    assert along("left_link2") == pytest.approx(0.3105)
    assert along("left_link4") - along("left_link2") == pytest.approx(0.40)
    assert along("left_link6") - along("left_link4") == pytest.approx(0.39)
    assert along("left_flange") - along("left_link6") == pytest.approx(0.078)


def test_only_tool_tips_collide_with_the_scene():
    model = load_model("table")
    robot_bodies = {model.body(f"{s}_base").id for s in ("left", "right")}
    for g in range(model.ngeom):
        body = model.geom_bodyid[g]
        root = body
        while model.body_parentid[root] not in (0,) and root not in robot_bodies:
            root = model.body_parentid[root]
        if root in robot_bodies and (model.geom_contype[g] or model.geom_conaffinity[g]):
            assert model.geom(g).name in ("left_tip", "right_tip")


def _build_wheel(out):
    """The wheel of a clean copy of the checkout (a ``build/`` folder left by an earlier build
    would otherwise leak its stale files into the wheel)."""
    src = out / "src"
    shutil.copytree(
        ROOT,
        src,
        ignore=shutil.ignore_patterns(
            ".git", ".venv", "build", "dist", "*.egg-info", "results", "runs", "__pycache__", ".*_cache"
        ),
    )
    subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(out), str(src)],
        check=True,
        capture_output=True,
    )
    (wheel,) = out.glob("dualarm_gym-*.whl")
    return wheel


@pytest.mark.slow
def test_wheel_ships_the_data_under_dualarm_gym_only(tmp_path):
    wheel = _build_wheel(tmp_path)
    names = zipfile.ZipFile(wheel).namelist()
    for xml in ["robot.xml", *(f"scene_{scene}.xml" for scene in SCENES.values())]:
        assert f"dualarm_gym/envs_assets/{xml}" in names
    assert "dualarm_gym/py.typed" in names
    for f in ("panda/arm.xml", "ur5e/meshes/wrist3.stl", "LICENSE-robosuite"):  # dualarm_gym.robots
        assert f"dualarm_gym/envs_assets/robots/{f}" in names
    assert "dualarm_gym/native/dualarm_step.c" in names  # the compiled step's source
    assert "dualarm_gym/train/hyperparams/ppo.yml" in names
    for name in ("table_JR", "table_JR_prime"):
        for f in ("model.zip", "vecnormalize.pkl", "agent.json"):
            assert f"dualarm_gym/agents/pretrained/{name}/{f}" in names
    for name in ("table_JR", "table_JR_prime", "cabinet_JR", "cabinet_JR_prime"):  # the held-out four
        for f in ("model.zip", "vecnormalize.pkl", "agent.json", "README.md", "heldout_metrics.json"):
            assert f"dualarm_gym/agents/pretrained/heldout/{name}/{f}" in names
    assert "dualarm_gym/agents/pretrained/heldout/baselines/oracle_cabinet_JR.json" in names
    assert "dualarm_gym/agents/pretrained/heldout/table_JR_best_rma/adaptation.pt" in names  # RMA's module
    made = "dualarm_gym/agents/pretrained/heldout/no_ft_offset"  # the diagnostic's own rows
    for f in (
        "cabinet_JR_prime_impedance/model.zip",
        "table_JR/vecnormalize.pkl",
        "baselines/oracle_table_JR_no_ft_offset.json",
    ):
        assert f"{made}/{f}" in names
    for folder in ("no_ft_offset_force_only", "no_ft_offset_low_noise"):
        assert f"dualarm_gym/agents/pretrained/heldout/{folder}/table_JR_delta_pose/model.zip" in names
    assert "dualarm_gym/train/hyperparams/heldout_low_noise.yml" in names
    # no generic import names (agents, train, envs_assets) at the top of site-packages
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert top == {"dualarm_gym"}
    # every package folder of the checkout is in the wheel (pyproject.toml lists them by hand)
    folders = {
        "agents": "dualarm_gym/agents",
        "train": "dualarm_gym/train",
        "envs_assets": "dualarm_gym/envs_assets",
    }
    for init in ROOT.glob("*/**/__init__.py"):
        rel = init.relative_to(ROOT).as_posix()
        first, _, rest = rel.partition("/")
        if first == "dualarm_gym":
            assert rel in names
        elif first in folders:
            assert f"{folders[first]}/{rest}" in names
    entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    scripts = zipfile.ZipFile(wheel).read(entry_points).decode()
    for line in (
        "dualarm-eval = dualarm_gym.cli.evaluate:main",
        "dualarm-info = dualarm_gym.cli.info:main",
        "dualarm-train = dualarm_gym.train.train:main",
    ):
        assert line in scripts
    # and nothing that must not ship: tests, byte code, a built library, run folders
    stray = [n for n in names if n.startswith(("tests/", "runs/")) or "__pycache__" in n or n.endswith(".so")]
    assert not stray, stray


USER_PROJECT_CHECK = """
import importlib.util, pathlib, sys
import agents, train  # the user's own packages, from the project folder
assert (agents.WHO, train.WHO) == ("user", "user"), (agents.__file__, train.__file__)
import dualarm_gym, dualarm_gym.agents, dualarm_gym.envs_assets, dualarm_gym.train.train
sys.path.remove(sys.path[0])  # without the project folder, ours must not answer to those names
for name in ("agents", "train", "envs_assets"):
    sys.modules.pop(name, None)
    assert importlib.util.find_spec(name) is None, name
m = dualarm_gym.load_model("cabinet")
print(m.nq, dualarm_gym.envs_assets.__file__)
agent = dualarm_gym.agents.load(dualarm_gym.agents.PRETRAINED_DIR / "table_JR_prime")
print(agent.env_id, agent.env_kwargs["jacobian"], dualarm_gym.agents.PRETRAINED_DIR)
from dualarm_gym.envs import DualArmEnv
e = DualArmEnv(backend="native"); e.reset(seed=0); e.step(e.action_space.sample())
print(dualarm_gym.native.library_path())
"""


@pytest.mark.slow
def test_non_editable_install_works_from_any_directory(tmp_path):
    """Build the wheel, install it (no deps, they come from this venv) into a fresh venv, load it
    from a user project that has packages of its own named ``agents`` and ``train``."""
    wheel = _build_wheel(tmp_path)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    deps = subprocess.run(
        [sys.executable, "-c", "import mujoco, pathlib; print(pathlib.Path(mujoco.__file__).parents[1])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(site, "deps.pth").write_text(deps + "\n")
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--no-deps", str(wheel)], check=True)
    project = tmp_path / "user_project"
    for name in ("agents", "train"):
        (project / name).mkdir(parents=True)
        (project / name / "__init__.py").write_text('WHO = "user"\n')
    (project / "check.py").write_text(USER_PROJECT_CHECK)
    out = subprocess.run(
        [str(py), "check.py"],
        check=True,
        capture_output=True,
        text=True,
        cwd=project,
        env={**os.environ, "DUALARM_GYM_CACHE_DIR": str(tmp_path / "cache")},
    ).stdout
    assert f"{site}/dualarm_gym/envs_assets" in out
    assert f"DualArmTable-v0 JR_prime {site}/dualarm_gym/agents/pretrained" in out
    assert str(tmp_path / "cache") in out  # the compiled step was built from the installed source
    assert (venv / "bin" / "dualarm-train").is_file() and (venv / "bin" / "dualarm-eval").is_file()
