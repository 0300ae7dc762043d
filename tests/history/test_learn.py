"""The learned ranking: the fit recovers known weights; the policies rank as they say."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.learn_helpers import config, synthetic_log

from graspd.errors import ConfigError, InputError
from graspd.history.learn import evaluate, fit_logistic, log_loss, rank1_success
from graspd.plan import Configuration
from graspd.planner.learned import FEATURES, LearnedModel, apply_policy


def test_fit_recovers_the_weights_of_a_known_logistic_model() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(size=(20000, 2)) * [2.0, 0.5] + [1.0, -3.0]
    true_w, true_b = np.array([1.5, -0.8]), 0.3
    z = true_b + ((x - [1.0, -3.0]) / [2.0, 0.5]) @ true_w
    y = (rng.random(len(x)) < 1 / (1 + np.exp(-z))).astype(float)
    m = fit_logistic(x, y, names=("Q", "FL"), l2=0.0)
    assert np.array(m.weights) == pytest.approx(true_w, abs=0.06)
    assert m.bias == pytest.approx(true_b, abs=0.06)
    assert log_loss(m.predict(x), y) < log_loss(np.full(len(y), y.mean()), y)


def test_policies_reorder_usable_configurations_and_leave_discarded_last() -> None:
    cs = [config(0.1, 2.0, 1), config(0.2, 6.0, 2), config(0.3, 4.0, 3), config(0.0, 9.0, 0)]
    eps = {1: 0.05, 2: 0.01, 3: 0.2, 0: 0.5}

    def epsilon_of(c: Configuration) -> float:
        return eps[c.index]

    assert [c.index for c in apply_policy(cs, epsilon_of, "q")] == [1, 2, 3, 0]
    by_tol = apply_policy(cs, epsilon_of, "tolerance")
    assert [(c.index, c.rank) for c in by_tol] == [(2, 1), (3, 2), (1, 3), (0, 0)]
    assert [c.index for c in apply_policy(cs, epsilon_of, "epsilon")] == [3, 1, 2, 0]
    # A model that only likes tolerance ranks like the tolerance policy, and annotates.
    w = [1.0 if n == "tolerance_mm" else 0.0 for n in FEATURES]
    model = LearnedModel(FEATURES, tuple(w), 0.0, (0.0,) * len(FEATURES), (1.0,) * len(FEATURES))
    learned = apply_policy(cs, epsilon_of, "learned", model)
    assert [c.index for c in learned] == [2, 3, 1, 0]
    assert learned[0].predicted_success == pytest.approx(1 / (1 + np.exp(-6.0)), abs=1e-4)
    with pytest.raises(ConfigError, match="needs a model"):
        apply_policy(cs, epsilon_of, "learned", None)


def test_a_malformed_model_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="unknown model feature"):
        LearnedModel(("nope",), (1.0,), 0.0, (0.0,), (1.0,))
    with pytest.raises(ConfigError, match="one length"):
        LearnedModel(("Q",), (1.0, 2.0), 0.0, (0.0,), (1.0,))
    with pytest.raises(ConfigError, match="scales > 0"):
        LearnedModel(("Q",), (1.0,), 0.0, (0.0,), (0.0,))
    with pytest.raises(ConfigError, match="needs features"):
        LearnedModel.from_json({"features": ["Q"]})


def test_leave_objects_out_learns_what_q_misses() -> None:
    ev = evaluate(synthetic_log())
    assert ev.objects == ["o0", "o1", "o2", "o3"]
    assert ev.cv_log_loss < ev.base_log_loss
    table = ev.rank1["3 mm / 3 deg"]
    assert table["learned"] > table["q"] + 0.3
    assert table["learned"] == table["tolerance"]
    assert dict(zip(ev.model.names, ev.model.weights, strict=True))["tolerance_mm"] > 0


def test_one_object_cannot_be_cross_validated() -> None:
    with pytest.raises(InputError, match="at least 2"):
        evaluate(synthetic_log(n_objects=1))


def test_two_configurations_of_one_grasp_are_judged_apart() -> None:
    # One pair gives ranks 1 and 2 (another spread): rank 1 (the better Q) always holds, rank 2
    # never; ranked by Q the policy must pick rank 1's rate, not the pair's mixed one.
    rows = [r for r in synthetic_log(n_objects=2) if r["source_index"] < 2]
    for r in rows:
        r["rank"], r["source_index"] = int(r["source_index"]) + 1, 0
        r["verdict"] = "held" if r["rank"] == 1 else "failed"
    assert rank1_success(rows, {})["3 mm / 3 deg"]["q"] == 1.0
