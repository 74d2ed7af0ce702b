"""The constant-residual search: it finds a known optimum, counts its budget, resumes, and its
result scores through the unified evaluation."""

import json

import numpy as np
import pytest

from dualarm_gym.agents.constant import ConstantAgent
from dualarm_gym.errors import DualArmError
from dualarm_gym.evaluation import runner
from dualarm_gym.experiments import baselines


def test_constant_agent_holds_its_action():
    agent = ConstantAgent([0.5, 0, 0, 0, 0, -1])
    a, _ = agent.predict(np.zeros(50))
    np.testing.assert_array_equal(a, np.float32([0.5, 0, 0, 0, 0, -1]))
    assert agent.predict(np.zeros((3, 50)))[0].shape == (3, 6)
    with pytest.raises(DualArmError, match="finite"):
        ConstantAgent([np.nan] * 6)


def test_search_improves_on_the_analytic_controller_within_its_budget(tmp_path, monkeypatch):
    """On the table at the paper's gains, where more force gain helps (the README's residual
    results), a short search beats the zero residual on its own objective, stays within budget
    (plus one generation), and a second call resumes from the saved state."""
    kwargs = {"episode_seconds": 1.5, "force_noise": 0.0}
    state = tmp_path / "search.state"
    zero, steps0 = baselines.episode_score(
        __import__("gymnasium").make("DualArmTable-v0", **kwargs), np.zeros(6), 0
    )
    result = baselines.search(
        "DualArmTable-v0",
        kwargs,
        [0],
        budget_steps=2000,
        objective="force_rmse",
        state_file=state,
        progress=False,
    )
    assert result["steps_used"] >= 2000 and result["steps_used"] < 2000 + 20 * steps0
    assert result["best_objective"] < zero["force_rmse"]
    assert state.is_file()
    more = baselines.search(
        "DualArmTable-v0",
        kwargs,
        [0],
        budget_steps=3000,
        objective="force_rmse",
        state_file=state,
        progress=False,
    )
    assert more["history"][: len(result["history"])] == result["history"]  # resumed, not restarted
    assert more["best_objective"] <= result["best_objective"]
    # the result is an agent for the unified evaluation
    out = tmp_path / "constant.json"
    out.write_text(json.dumps(more))
    agent = runner.load_agent(str(out))
    np.testing.assert_allclose(agent.action, more["constant_action"], rtol=1e-6)
    assert runner.agent_settings(out) == ("DualArmTable-v0", kwargs)
