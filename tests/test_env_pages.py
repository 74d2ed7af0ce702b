"""The env pages in docs/envs are what dualarm_gym.envs.pages makes from the code, and their
spaces are the envs' own (``python -m dualarm_gym.envs.pages --write docs/envs`` rewrites them)."""

import re
from pathlib import Path

import gymnasium as gym
import pytest

import dualarm_gym  # noqa: F401  (registers the ids)
from dualarm_gym.envs import ENV_IDS
from dualarm_gym.envs.pages import env_page
from dualarm_gym.errors import DualArmError
from dualarm_gym.layout import ACTION_MODES

ROOT = Path(__file__).resolve().parents[1]
PAGES = ROOT / "docs" / "envs"


def _size(page: str, label: str) -> int:
    m = re.search(rf"^\| {label} \| `Box\([^,]+, [^,]+, \((\d+),\), float32\)` \|$", page, re.M)
    assert m, f"no {label} row on the page"
    return int(m.group(1))


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_committed_page_is_the_generated_one(env_id):
    path = PAGES / f"{env_id}.md"
    assert path.is_file(), f"{path} is missing: run python -m dualarm_gym.envs.pages --write docs/envs"
    assert path.read_text(encoding="utf-8") == env_page(env_id), (
        f"{path} differs from the code: run python -m dualarm_gym.envs.pages --write docs/envs"
    )


def test_every_page_has_an_id_and_gymnasiums_sections():
    assert {p.stem for p in PAGES.glob("*.md")} == set(ENV_IDS)
    sections = [
        "Description", "Action Space", "Observation Space", "Rewards",
        "Starting State", "Episode End", "Arguments", "Version History",
    ]  # fmt: skip
    for env_id in ENV_IDS:
        headings = re.findall(r"^## (.+)$", env_page(env_id), re.M)
        assert headings == sections


@pytest.mark.parametrize("env_id", list(ENV_IDS))
def test_page_spaces_are_the_envs(env_id):
    page = env_page(env_id)
    env = gym.make(env_id, backend="numpy")
    try:
        assert _size(page, "Observation Space") == env.observation_space.shape[0]
        assert _size(page, "Action Space") == env.action_space.shape[0]
        rows = re.findall(r"^\| (\d+(?:-\d+)?) \| `(\w+)` \| (\d+) \|", page, re.M)
        assert {name: int(size) for _, name, size in rows} == dict(env.unwrapped.observation_structure)
    finally:
        env.close()
    for mode in ACTION_MODES:
        m = re.search(rf'^`action_mode="{mode}"`: `Box\(-1.0, 1.0, \((\d+),\), float32\)`$', page, re.M)
        assert m, f"no action_mode={mode!r} space on the page"
        env = gym.make(env_id, action_mode=mode, backend="numpy")
        assert int(m.group(1)) == env.action_space.shape[0]
        env.close()


def test_unknown_id_lists_the_ids():
    with pytest.raises(DualArmError, match="DualArmTable-v0"):
        env_page("DualArmTabel-v0")
