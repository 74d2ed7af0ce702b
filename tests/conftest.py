import copy
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

# CI sets DUALARM_GYM_REQUIRE_EXTRAS=1 (scripts/test.sh): there a test that would skip because an
# optional dependency (the [train] extras: stable_baselines3, torch, yaml) cannot be imported is a
# failure, so a broken install cannot pass as a green run with the training tests skipped.
REQUIRE_EXTRAS = os.environ.get("DUALARM_GYM_REQUIRE_EXTRAS", "") not in ("", "0")


def _missing_import(report) -> str | None:
    """The reason of a skip raised by ``pytest.importorskip``, or ``None``."""
    if not report.skipped:
        return None
    longrepr = report.longrepr
    reason = longrepr[2] if isinstance(longrepr, tuple) else str(longrepr)
    return reason if "could not import" in reason else None


def _fail_missing_extra(report) -> None:
    reason = _missing_import(report) if REQUIRE_EXTRAS else None
    if reason is not None:
        report.outcome = "failed"
        report.longrepr = f"DUALARM_GYM_REQUIRE_EXTRAS=1, so a missing extra is an error: {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    _fail_missing_extra(outcome.get_result())


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    _fail_missing_extra(outcome.get_result())


def _hyperparams_file(folder, name: str, episode_seconds: float, **ppo):
    """The shipped PPO YAML's ``DualArmTable-v0`` entry with ``ppo`` changed and shorter episodes,
    written to ``folder/name``."""
    yaml = pytest.importorskip("yaml")
    from dualarm_gym.agents import run_config

    table = yaml.safe_load(run_config.DEFAULT_HYPERPARAMS.read_text())
    entry = table["DualArmTable-v0"]
    entry.update(copy.deepcopy(ppo))  # the caller's env_kwargs stay as they are
    entry["env_kwargs"]["episode_seconds"] = episode_seconds
    path = folder / name
    path.write_text(yaml.safe_dump({"DualArmTable-v0": entry}))
    return path


@pytest.fixture
def fast_hyperparams(tmp_path):
    """The shipped YAML with a tiny rollout and schedule, so a run takes seconds."""
    return _hyperparams_file(
        tmp_path, "ppo_fast.yml", 1, n_steps=256, batch_size=128, n_epochs=2, checkpoint_every=512,
        eval_every=512, n_eval_episodes=1, keep_checkpoints=2,
    )  # fmt: skip


@pytest.fixture
def tiny_hyperparams(tmp_path):
    """Seconds per trial: 64-step rollouts of 2 envs, 0.5 s episodes, a checkpoint every 256 steps."""
    return _hyperparams_file(
        tmp_path, "ppo_tiny.yml", 0.5, n_steps=64, batch_size=64, n_epochs=1, checkpoint_every=256,
        keep_checkpoints=2, eval_every=10**6, n_eval_episodes=1, n_envs=2,
    )  # fmt: skip
