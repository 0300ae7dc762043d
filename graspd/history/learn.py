"""Fit the learned ranking from the execution log and judge it on objects it has not seen.

Logistic regression of P(held) on the configuration's features (``planner.learned``), fitted
by Newton's method on the log-loss with a small L2 penalty (numpy only), features standardised
on the training rows. Evaluation is leave-objects-out cross-validation: for each object, the
model is fitted on the other objects' rows and scored on this one's, giving the
cross-validated log-loss and, per noise level, the rank-1 success of each policy: the success
rate, in the log, of the configuration the policy would put first among those tried on the
object.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from graspd.errors import InputError
from graspd.history.schema import Row
from graspd.planner.learned import FEATURES, POLICIES, LearnedModel, matrix

Array = NDArray[np.float64]


def fit_logistic(x: Array, y: Array, names: Sequence[str] = FEATURES, l2: float = 1.0,
                 iterations: int = 50) -> LearnedModel:
    """Minimise mean log-loss + l2/(2n) |w|^2 over standardised features (Newton steps)."""
    n, d = x.shape
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale[scale < 1e-12] = 1.0
    z = np.hstack([np.ones((n, 1)), (x - mean) / scale])
    p0 = min(max(float(y.mean()), 1e-3), 1 - 1e-3)
    theta = np.zeros(d + 1)
    theta[0] = math.log(p0 / (1 - p0))
    penalty = np.full(d + 1, l2)
    penalty[0] = 0.0
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-np.clip(z @ theta, -50, 50)))
        grad = z.T @ (p - y) / n + penalty * theta / n
        hess = (z * (p * (1 - p))[:, None]).T @ z / n + np.diag(penalty) / n + 1e-9 * np.eye(
            d + 1)
        step = np.linalg.solve(hess, grad)
        theta -= step
        if float(np.abs(step).max()) < 1e-10:
            break
    return LearnedModel(tuple(names), tuple(float(v) for v in theta[1:]), float(theta[0]),
                        tuple(float(v) for v in mean), tuple(float(v) for v in scale))


def log_loss(p: Array, y: Array) -> float:
    p = np.clip(p, 1e-6, 1 - 1e-6)
    return float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))


@dataclass
class Evaluation:
    """What ``graspd learn`` prints (and ``--json`` writes)."""

    model: LearnedModel
    rows: int
    objects: list[str]
    cv_log_loss: float
    base_log_loss: float  # predicting the training success rate for everything
    rank1: dict[str, dict[str, float]] = field(default_factory=dict)  # noise -> policy -> rate

    def to_json(self) -> dict[str, Any]:
        return {"rows": self.rows, "objects": self.objects, "model": self.model.to_json(),
                "cv_log_loss": round(self.cv_log_loss, 4),
                "base_log_loss": round(self.base_log_loss, 4), "rank1_success": self.rank1}


def usable_rows(rows: Sequence[Row]) -> list[Row]:
    """Rows with a feature vector and an outcome of the grasp itself (not aborted)."""
    return [r for r in rows if isinstance(r.get("features"), dict)
            and all(n in r["features"] for n in FEATURES) and r["verdict"] != "aborted"]


def noise_label(r: Row) -> str:
    n = r.get("noise") or {}
    return f"{float(n.get('pose_mm', 0.0)):g} mm / {float(n.get('angle_deg', 0.0)):g} deg"


def evaluate(rows: Sequence[Row], l2: float = 1.0) -> Evaluation:
    """Fit on all rows, cross-validate leaving one object out at a time (see the module doc)."""
    rows = usable_rows(rows)
    objects = sorted({str(r["object"]) for r in rows})
    if len(objects) < 2:
        raise InputError(f"learn: the log has usable executions of {len(objects)} object(s); "
                         "leave-objects-out needs at least 2 (run graspd trials)")
    x = matrix([r["features"] for r in rows])
    y = np.array([1.0 if r["verdict"] == "held" else 0.0 for r in rows])
    obj = np.array([str(r["object"]) for r in rows])
    out_of_fold = np.zeros(len(rows))
    base = np.zeros(len(rows))
    fold_models: dict[str, LearnedModel] = {}
    for o in objects:
        test = obj == o
        m = fit_logistic(x[~test], y[~test], l2=l2)
        fold_models[o] = m
        out_of_fold[test] = m.predict(x[test])
        base[test] = min(max(float(y[~test].mean()), 1e-3), 1 - 1e-3)
    ev = Evaluation(fit_logistic(x, y, l2=l2), len(rows), objects, log_loss(out_of_fold, y),
                    log_loss(base, y))
    ev.rank1 = rank1_success(rows, fold_models)
    return ev


def rank1_success(rows: Sequence[Row], fold_models: Mapping[str, LearnedModel]
                  ) -> dict[str, dict[str, float]]:
    """Per noise level and policy: the mean over objects of the success rate of the
    configuration the policy ranks first among those tried on the object."""
    groups: dict[tuple[str, str], dict[tuple[Any, ...], list[Row]]] = defaultdict(
        lambda: defaultdict(list))
    for r in rows:
        # A configuration is its grasp and its rank: one pair can give two (another spread).
        groups[(noise_label(r), str(r["object"]))][
            (r["kind"], r["source_index"], r["thumb"], r.get("rank"))].append(r)
    table: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for (noise, o), configs in groups.items():
        cands = list(configs.values())
        feats = [c[0]["features"] for c in cands]
        rate = [sum(r["verdict"] == "held" for r in c) / len(c) for c in cands]
        learned = fold_models[o].predict(matrix(feats)) if o in fold_models else None
        picks = {"q": min(range(len(cands)), key=lambda i: (feats[i]["Q"], i)),
                 "epsilon": min(range(len(cands)), key=lambda i: (-feats[i]["epsilon"], i)),
                 "tolerance": min(range(len(cands)), key=lambda i: (-feats[i]["tolerance_mm"],
                                                                    i))}
        if learned is not None:
            picks["learned"] = min(range(len(cands)), key=lambda i: (-float(learned[i]), i))
        for policy, i in picks.items():
            table[noise][policy].append(rate[i])
    return {noise: {p: round(sum(v) / len(v), 4) for p in POLICIES if (v := table[noise][p])}
            for noise in sorted(table, key=lambda s: float(s.split()[0]))}
