"""Many trials: the plan of work, a process pool, the log, the progress bar and the summary.

Each trial's seed is derived from the base seed and the trial's place in the plan of work
(sample, rank, noise level, repetition), never from the order in which workers pick them up,
so a run is reproducible for any ``--jobs``.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspd import logs
from graspd.config import Config
from graspd.history.learn import noise_label, rank1_success
from graspd.history.log import ExecutionLog
from graspd.history.schema import Row
from graspd.plan import Configuration, Plan
from graspd.planner.learned import model_of
from graspd.trials.run import TrialSpec, plan_for, run_trial, seed_plans

Progress = Callable[[int, int, float], None]  # done, total, seconds so far


def plan_of_work(samples: Sequence[str], ranks: int, n: int,
                 noise: Sequence[tuple[float, float]], seed: int) -> list[TrialSpec]:
    """Every (sample, rank 1..ranks, noise level, repetition), each with its own seed."""
    specs = []
    for si, sample in enumerate(samples):
        for rank in range(1, ranks + 1):
            for ni, (pose_mm, angle_deg) in enumerate(noise):
                for i in range(n):
                    s = int(np.random.SeedSequence([seed, si, rank, ni, i]).generate_state(1)[0])
                    specs.append(TrialSpec(sample, rank, pose_mm, angle_deg, s))
    return specs


_WORKER_CFG: Config | None = None


def _init_worker(cfg: Config, plans: Mapping[str, tuple[Plan, list[Configuration]]],
                 pool_worker: bool = True) -> None:
    global _WORKER_CFG
    _WORKER_CFG = cfg
    seed_plans(cfg, plans)
    if pool_worker:  # a worker process's own logging; the serial path keeps the caller's
        logs.setup("error", stream=sys.stderr)


def _run_chunk(specs: Sequence[TrialSpec]) -> list[Row | None]:
    assert _WORKER_CFG is not None
    return [run_trial(_WORKER_CFG, s) for s in specs]


@dataclass
class TrialsRun:
    """What a run produced."""

    rows: list[Row] = field(default_factory=list)
    skipped: int = 0  # trials of ranks a sample does not have
    wall_s: float = 0.0
    jobs: int = 1

    @property
    def per_s(self) -> float:
        return len(self.rows) / self.wall_s if self.wall_s > 0 else 0.0


def run_trials(cfg: Config, specs: Sequence[TrialSpec], jobs: int = 2,
               log: ExecutionLog | None = None, progress: Progress | None = None,
               chunk: int = 4) -> TrialsRun:
    """Run ``specs`` on ``jobs`` processes (1: in this process), recording each row in ``log``
    as it arrives (one transaction each)."""
    out = TrialsRun(jobs=jobs)
    t0 = time.perf_counter()
    done = 0

    def take(results: Sequence[Row | None], n_specs: int) -> None:
        nonlocal done
        for row in results:
            if row is None:
                out.skipped += 1
                continue
            out.rows.append(row)
            if log is not None:
                log.record(row)
        done += n_specs
        if progress is not None:
            progress(done, len(specs), time.perf_counter() - t0)

    chunks = [list(specs[i:i + chunk]) for i in range(0, len(specs), chunk)]
    if jobs <= 1:
        _init_worker(cfg, {}, pool_worker=False)
        for c in chunks:
            take(_run_chunk(c), len(c))
    else:
        # A single-threaded parent forks its workers: they start at once, with its imports,
        # plans and caches (forkserver workers import and warm up for a second first). With
        # other Python threads running (a test session, a host program) a fork could copy a
        # lock that one of them holds: forkserver then. (Native pools, OpenBLAS's and
        # OpenCV's, survive a fork: the child's first use starts its own.)
        ctx = multiprocessing.get_context("fork" if threading.active_count() == 1
                                          else "forkserver")
        plans = {s: plan_for(cfg, s) for s in dict.fromkeys(spec.sample for spec in specs)}
        with concurrent.futures.ProcessPoolExecutor(jobs, mp_context=ctx,
                                                    initializer=_init_worker,
                                                    initargs=(cfg, plans)) as pool:
            futures = {pool.submit(_run_chunk, c): len(c) for c in chunks}
            for fut in concurrent.futures.as_completed(futures):
                take(fut.result(), futures[fut])
    out.wall_s = time.perf_counter() - t0
    return out


def usable_samples(cfg: Config, samples: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """The samples with at least one usable configuration, and why the others have none."""
    ok, why = [], {}
    for s in samples:
        plan, usable = plan_for(cfg, s)
        if usable:
            ok.append(s)
        else:
            reasons = "; ".join(f"{stage}: " + ", ".join(f"{k} {v}" for k, v in c.items())
                                for stage, c in plan.rejections.items() if c)
            why[s] = f"no usable configuration ({reasons or 'nothing found'})"
    return ok, why


def summary(cfg: Config, result: TrialsRun) -> dict[str, Any]:
    """Success by noise and rank, by sample (rank 1), and rank-1 success per policy."""
    rows = result.rows
    by: dict[tuple[str, int], list[bool]] = defaultdict(list)
    by_sample: dict[tuple[str, str], list[bool]] = defaultdict(list)
    verdicts: dict[str, int] = defaultdict(int)
    for r in rows:
        held = r["verdict"] == "held"
        by[(noise_label(r), r["rank"])].append(held)
        if r["rank"] == 1:
            by_sample[(r["object"], noise_label(r))].append(held)
        verdicts[r["verdict"]] += 1
    noises = sorted({k[0] for k in by}, key=lambda s: float(s.split()[0]))
    ranks = sorted({k[1] for k in by})
    model = model_of(cfg.ranking)
    folds = {str(r["object"]): model for r in rows} if model is not None else {}
    return {
        "trials": len(rows), "skipped": result.skipped, "wall_s": round(result.wall_s, 3),
        "trials_per_s": round(result.per_s, 2), "jobs": result.jobs,
        "verdicts": dict(verdicts),
        "success_by_noise_rank": {n: {str(k): round(sum(by[(n, k)]) / len(by[(n, k)]), 4)
                                      for k in ranks if by[(n, k)]} for n in noises},
        "rank1_success_by_sample": {s: {n: round(sum(v) / len(v), 4)
                                        for (s2, n), v in sorted(by_sample.items()) if s2 == s}
                                    for s in sorted({k[0] for k in by_sample})},
        "rank1_success_by_policy": rank1_success(rows, folds),
    }


def render(s: dict[str, Any]) -> str:
    """The summary as tables."""
    lines = [f"{s['trials']} trials in {s['wall_s']:.1f} s ({s['trials_per_s']:.1f}/s on "
             f"{s['jobs']} process(es)); " + ", ".join(f"{v} {k}" for k, v in
                                                       sorted(s["verdicts"].items()))]
    table = s["success_by_noise_rank"]
    ranks = sorted({int(k) for row in table.values() for k in row})
    lines.append("success by noise (pose sd / angle sd) and rank:")
    lines.append(f"  {'noise':<18}" + "".join(f"{'rank ' + str(k):>9}" for k in ranks))
    for noise, row in table.items():
        lines.append(f"  {noise:<18}" + "".join(
            f"{100 * row[str(k)]:>8.1f}%" if str(k) in row else f"{'-':>9}" for k in ranks))
    pol = s["rank1_success_by_policy"]
    names = ("q", "epsilon", "tolerance", "learned")
    lines.append("rank-1 success if ranked by (among the configurations tried):")
    lines.append(f"  {'noise':<18}" + "".join(f"{p:>11}" for p in names))
    for noise, row in pol.items():
        lines.append(f"  {noise:<18}" + "".join(
            f"{100 * row[p]:>10.1f}%" if p in row else f"{'-':>11}" for p in names))
    lines.append("rank-1 success by sample:")
    for sample, row in s["rank1_success_by_sample"].items():
        lines.append(f"  {sample:<14} " + ", ".join(f"{n}: {100 * v:.0f}%"
                                                   for n, v in row.items()))
    return "\n".join(lines)
