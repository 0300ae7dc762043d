"""The compiled kernels (numba) against the numpy code they replace: the same results, on the
bundled samples end to end and on random inputs piece by piece; and when they are used."""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
from helpers.kernels import sample_config, spy_on, with_kernels
from helpers.random_polygons import polygons
from helpers.shapes import make_object, ngon
from hypothesis import HealthCheck, given, settings
from test_hand_search import _random_rows

from graspd.calibration import Calibration
from graspd.config import Config
from graspd.errors import ConfigError
from graspd.plan import Plan
from graspd.planner import forceclosure, geometry, kernels, optimize, refine
from graspd.planner.hands import barrett
from graspd.planner.hands.tripods import TripodEvaluator, orientation_runs, tripod_rows
from graspd.planner.pipeline import plan_image
from graspd.samples import SAMPLES
from graspd.vision.render import render_polygons

pytest.importorskip("numba")

from graspd.planner.hands import tripod_kernel
from graspd.planner.hull_kernel import hull_epsilon_columns


def assert_same_plans(a: Plan, b: Plan) -> None:
    """The same pairs, triplets and ranked configurations, numbers to round-off (a flat
    optimum of Q moves with the last bit of atan2: up to ~1e-9 rad in theta, which near a
    pole of the hand's solution is ~1e-6 in the spread and the extensions)."""
    assert len(a.pairs) == len(b.pairs) and len(a.triplets) == len(b.triplets)
    for p, q in zip(a.pairs + a.triplets, b.pairs + b.triplets, strict=True):
        assert p.regions == q.regions
        np.testing.assert_allclose(p.contacts_mm, q.contacts_mm, rtol=0, atol=1e-12)
    assert [(c.source, c.index, c.thumb, c.rank) for c in a.configurations] == \
        [(c.source, c.index, c.thumb, c.rank) for c in b.configurations]
    for c, d in zip(a.configurations, b.configurations, strict=True):
        np.testing.assert_allclose(
            [c.theta_deg, c.spread_deg, *c.extensions_mm, c.tolerance_mm],
            [d.theta_deg, d.spread_deg, *d.extensions_mm, d.tolerance_mm], rtol=0, atol=1e-5)
        assert pytest.approx(d.Q, rel=1e-9) == c.Q


@pytest.mark.parametrize("cones", [True, False])
def test_every_sample_plans_the_same_with_and_without_kernels(
        cones: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    searched: set[str] = set()  # which parametrisations the compiled contact search ran
    compiled_search = refine._compiled_search

    def spy(tab: Any, lo: np.ndarray, hi: np.ndarray, to_u: Any) -> Any:
        searched.add(f"{lo.shape[1]} {'faces' if to_u is not None else 'contacts'}")
        return compiled_search(tab, lo, hi, to_u)

    monkeypatch.setattr(refine, "_compiled_search", spy)
    cfg = Config()
    cfg = dataclasses.replace(cfg, hand_model=dataclasses.replace(cfg.hand_model,
                                                                   forces_in_cones=cones))
    compiled_searches = 0
    for name in SAMPLES:
        image, scfg = sample_config(name, cfg)
        numpy_plan = plan_image(image, with_kernels(scfg, "numpy"))
        compiled = plan_image(image, with_kernels(scfg, "numba"))
        assert_same_plans(numpy_plan, compiled)
        compiled_searches += len(compiled.triplets)
    # The premise: the samples exercise the wrist search and every contact search.
    assert compiled_searches > 100
    assert searched == {"2 contacts", "3 contacts", "2 faces"}


def test_random_polygons_plan_the_same_with_and_without_kernels() -> None:
    cfg = dataclasses.replace(Config(), calibration=dataclasses.replace(Config().calibration,
                                                                         mm_per_px=0.3))
    seen = {"pairs": 0, "triplets": 0}

    @settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow],
              database=None)
    @given(polygons())
    def each(poly: np.ndarray) -> None:
        image = render_polygons([[poly]], Calibration.from_scale(0.3), 640, 480)
        want = plan_image(image, with_kernels(cfg, "numpy"))
        got = plan_image(image, with_kernels(cfg, "numba"))
        assert_same_plans(want, got)
        seen["pairs"] += len(got.pairs)
        seen["triplets"] += len(got.triplets)

    each()
    assert min(seen["pairs"], seen["triplets"]) > 10, seen  # the premise: refinement ran


@pytest.mark.parametrize(("seed", "cones"), [(3, True), (4, False), (5, True)])
def test_wrist_search_kernel_equals_the_numpy_search(seed: int, cones: bool) -> None:
    hand, scene, trips = _random_rows(seed, 60, cones)
    rows = tripod_rows(list(enumerate(trips)), scene, hand.eta_mm)
    ev = TripodEvaluator(rows, hand.bounds)
    runs, h = orientation_runs(rows, hand.bounds, math.radians(hand.cfg.theta_step_deg))
    with np.errstate(all="ignore"):
        want = optimize.search(ev, rows.size, runs, h, 2 * math.pi, ev.prune)
        got = tripod_kernel.search_rows(ev, rows.size, runs, h, 2 * math.pi)
    assert want.found.sum() >= 10  # the premise: feasible rows to compare
    np.testing.assert_array_equal(got.found, want.found)
    np.testing.assert_allclose(got.t[want.found], want.t[want.found], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.f[want.found], want.f[want.found], rtol=1e-12)


def test_hull_kernel_is_bit_for_bit_the_numpy_hull() -> None:
    rng = np.random.default_rng(11)
    for n_contacts in (2, 3):
        c = rng.normal(0.0, 20.0, (3000, n_contacts, 2))
        n = rng.normal(0.0, 1.0, (3000, n_contacts, 2))
        n[:200] = n[:200, :1]  # parallel normals: flat hulls or none in closure
        c[200:400, 1:] = c[200:400, :1]  # coincident contacts
        w = forceclosure.wrench_columns(c, n, 0.3, np.zeros(2), 15.0)
        want = forceclosure.hull_epsilon_columns(w)
        assert 0.01 < np.mean(want > 0) < 0.9  # the premise: both verdicts occur
        np.testing.assert_array_equal(hull_epsilon_columns(np.ascontiguousarray(w)), want)


def test_epsilon_kernel_is_bit_for_bit_the_numpy_epsilon() -> None:
    rng = np.random.default_rng(12)
    for n_contacts in (2, 3):
        B = 2000
        c = rng.normal(0.0, 20.0, (B, n_contacts, 2))
        n = rng.normal(0.0, 1.0, (B, n_contacts, 2))  # not unit: both normalise them
        for mu, center, scale in ((0.3, np.zeros(2), 15.0),
                                  (rng.uniform(0.0, 0.6, (B, n_contacts)),
                                   rng.normal(0.0, 5.0, (B, 2)), rng.uniform(5.0, 30.0, B))):
            want = forceclosure.epsilon(c, n, mu, center, scale)
            assert 0.01 < np.mean(want > 0) < 0.9  # the premise: both verdicts occur
            with kernels.scope("numba"):
                got = forceclosure.epsilon(c, n, mu, center, scale)
            np.testing.assert_array_equal(got, want)


def test_verification_kernel_is_bit_for_bit_the_numpy_verification() -> None:
    rng = np.random.default_rng(13)
    obj = make_object(ngon(6, 40.0), step_mm=0.5)
    cfg = Config().planner
    B = 1500
    for n_contacts, with_focus in ((2, False), (3, True), (3, False)):
        angle = rng.uniform(0, 2 * np.pi, (B, 1)) + np.arange(n_contacts) * 2 * np.pi / n_contacts
        ring = np.stack([np.cos(angle), np.sin(angle)], axis=2)
        c = np.array([100.0, 100.0]) + 30.0 * ring + rng.normal(0.0, 4.0, (B, n_contacts, 2))
        normals = -ring + rng.normal(0.0, 0.25, (B, n_contacts, 2))  # roughly inward
        normals /= np.linalg.norm(normals, axis=2, keepdims=True)
        error = rng.uniform(0.0, 18.0, (B, n_contacts))  # some beyond beta: no certificate
        focus = (c.mean(axis=1) + rng.normal(0.0, 6.0, (B, 2))) if with_focus else None
        want = geometry.verified_epsilon(c, normals, error, obj, cfg, focus)
        assert 0.05 < np.mean(want > 0) < 0.95  # the premise: both verdicts occur
        if with_focus:  # and, with a focus, both of its certificates
            robust_deg = np.clip(cfg.beta_deg - error - cfg.normal_tolerance_deg, 0.0, 89.0)
            by_focus = geometry.focus_closure(c, normals, focus, robust_deg)
            assert by_focus.any() and (~by_focus & (want > 0)).any()
        with kernels.scope("numba"):
            got = geometry.verified_epsilon(c, normals, error, obj, cfg, focus)
        np.testing.assert_array_equal(got, want)


def test_hull_dispatch_follows_the_scope(monkeypatch: pytest.MonkeyPatch) -> None:
    import graspd.planner.hull_kernel as hk

    calls: list[int] = []
    spy_on(monkeypatch, hk, "hull_epsilon_columns", calls, lambda args: args[0].shape[2])
    w = forceclosure.wrench_columns(np.array([[[0.0, 10.0], [0.0, -10.0]]]),
                                    np.array([[[0.0, -1.0], [0.0, 1.0]]]), 0.3, np.zeros(2), 10.0)
    forceclosure.hull_epsilon_columns(w)
    assert calls == []
    with kernels.scope("numba"):
        assert forceclosure.hull_epsilon_columns(w)[0] > 0
    assert calls == [1]


def test_constants_agree_with_the_numpy_search() -> None:
    assert tripod_kernel.T_TOL == optimize._T_TOL
    assert tripod_kernel.RESCUE_TOL == optimize._RESCUE_TOL
    assert tripod_kernel.PENALTY_CAP == optimize._PENALTY_CAP
    assert tripod_kernel.BRENT_STEPS == optimize._BRENT_STEPS
    assert tripod_kernel.PROBE_REL == optimize._PROBE_REL
    assert tripod_kernel.INV_PHI == optimize._INV_PHI


def test_which_implementation_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    assert not kernels.use("numpy")
    monkeypatch.setattr(kernels, "_status", None)
    assert not kernels.use("auto")  # not loaded in this process: one-shot commands stay numpy
    assert kernels.use("numba")  # loads them
    assert kernels.status().loaded and kernels.use("auto")
    with kernels.scope("numpy"):
        assert not kernels.on()
    with kernels.scope("auto"):
        assert kernels.on()
    assert not kernels.on()  # outside any scope


def test_numba_asked_for_but_not_installed_is_a_config_error(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(kernels, "_status", None)
    monkeypatch.setattr(kernels, "available", lambda: False)
    with pytest.raises(ConfigError, match=r"planner\.kernels.*numba is not installed"):
        kernels.use("numba")
    assert kernels.load().describe().startswith("numpy (numba is not installed")
    assert not kernels.use("auto")


@contextmanager
def held_compile(monkeypatch: pytest.MonkeyPatch, fail: bool = False) -> Iterator[threading.Event]:
    """Kernels not loaded yet, and a compile that runs until the yielded event is set (then
    raises when ``fail``); on the way out the compile is released and its thread joined, so
    that no loader outlives the test (and writes the status of the tests after it)."""
    monkeypatch.setattr(kernels, "_status", None)
    monkeypatch.setattr(kernels, "_loader", None)
    go = threading.Event()

    def compile_all() -> None:
        assert go.wait(30)
        if fail:
            raise RuntimeError("LLVM ran out of memory")

    monkeypatch.setattr(kernels, "compile_all", compile_all)
    try:
        yield go
    finally:
        go.set()
        if kernels._loader is not None:
            kernels._loader.join(30)


def test_a_first_compile_goes_on_in_the_background_on_numpy(
        monkeypatch: pytest.MonkeyPatch) -> None:
    with held_compile(monkeypatch) as go:
        got = kernels.load_in_background(0.05)
        assert got.loading and not got.loaded
        assert got.describe() == "numpy (the numba kernels are loading in the background)"
        assert not kernels.use("auto")  # plans meanwhile: numpy
        assert kernels.load_in_background(0.0).loading  # one loader, however often asked
        go.set()
        assert kernels._loader is not None
        kernels._loader.join(30)
        assert kernels.status().loaded and not kernels.status().loading
        assert kernels.use("auto")  # the next plan runs them
        assert kernels.load_in_background(0.0).loaded


def test_a_load_within_the_wait_is_done_when_it_returns(
        monkeypatch: pytest.MonkeyPatch) -> None:
    with held_compile(monkeypatch) as go:
        go.set()
        assert kernels.load_in_background(30.0).loaded


def test_a_background_compile_that_fails_says_why_and_stays_numpy(
        monkeypatch: pytest.MonkeyPatch) -> None:
    with held_compile(monkeypatch, fail=True) as go:
        kernels.load_in_background(0.0)
        go.set()
        assert kernels._loader is not None
        kernels._loader.join(30)
        got = kernels.status()
        assert not got.loaded and not got.loading
        assert got.why_not == "loading the numba kernels failed: LLVM ran out of memory"
        assert not kernels.use("auto")
        with pytest.raises(ConfigError, match="LLVM ran out of memory"):
            kernels.use("numba")


def test_the_hand_uses_the_kernel_only_inside_a_kernels_scope(
        monkeypatch: pytest.MonkeyPatch) -> None:
    used: list[int] = []
    spy_on(monkeypatch, tripod_kernel, "search_rows", used, lambda args: 1)
    image, cfg = sample_config("triangle", Config())
    plan_image(image, with_kernels(cfg, "numpy"))
    assert used == []
    plan_image(image, with_kernels(cfg, "numba"))
    assert used == [1]
    assert barrett.kernels is kernels


def test_every_kernel_module_is_warmed_up_by_load() -> None:
    import importlib
    import pkgutil

    import graspd

    found = {m.name for m in pkgutil.walk_packages(graspd.__path__, "graspd.")
             if m.name.endswith("_kernel")}
    assert found == set(kernels.MODULES)
    for name in kernels.MODULES:
        assert callable(importlib.import_module(name).warm_up)


def test_the_cache_directory_is_named_by_the_kernel_sources(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Any) -> None:
    import sys

    monkeypatch.delitem(sys.modules, "numba")  # as before numba's first import
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    first = kernels.use_versioned_cache()
    assert first.startswith(str(tmp_path / "graspd" / "numba"))
    assert kernels.use_versioned_cache() == first  # a child process inherits it as it is
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "base"))
    again = kernels.use_versioned_cache()
    assert again == str(tmp_path / "base" / first.rsplit("/", 1)[1])
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "base"))
    monkeypatch.setattr(kernels, "MODULES", kernels.MODULES[:-1])  # other sources
    assert kernels.use_versioned_cache() != again


def test_numba_imported_first_still_caches_in_the_versioned_directory(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Any) -> None:
    """numba reads NUMBA_CACHE_DIR once, at its import; a kernel decorated after
    ``use_versioned_cache`` caches where numba's config then says, so the config is set too
    (else a process that imported numba first - a test's importorskip - caches every kernel
    next to its source, keyed by that one file)."""
    import numba.core.config

    monkeypatch.setattr(numba.core.config, "CACHE_DIR", "")  # as imported without the variable
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    got = kernels.use_versioned_cache()
    assert got.startswith(str(tmp_path / "graspd" / "numba"))
    assert got == numba.core.config.CACHE_DIR


@pytest.mark.subprocess
def test_python_m_kernels_compiles_them_and_says_so() -> None:
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "graspd.planner.kernels"], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("numba kernels loaded in")


_NO_NEW_SIGNATURES = """
import sys
from numba.core.registry import CPUDispatcher
from graspd.bench.run import sample_image
from graspd.config import Config
from graspd.planner import kernels
from graspd.planner.pipeline import plan_image
from graspd.samples import SAMPLES

def signatures():
    return {(o.__module__, o.__name__, str(s)) for n, m in list(sys.modules.items())
            if n.startswith("graspd") for o in vars(m).values()
            if isinstance(o, CPUDispatcher) for s in o.signatures}

assert kernels.load().loaded
after_load = signatures()
cfg = Config()
with kernels.scope("numba"):
    for name in SAMPLES:
        image, scfg = sample_image(name, cfg)
        plan_image(image, scfg)
        plan_image(image, scfg, keep_all=True)
new = signatures() - after_load
print("\\n".join(sorted(f"{m}.{f}{s}" for m, f, s in new)))
"""


@pytest.mark.subprocess
def test_the_warm_up_compiles_every_signature_the_pipeline_calls() -> None:
    """A kernel called with a layout its warm-up did not compile (an F-ordered array where
    the warm-up passed a C one) is compiled at its first call instead: ~25 s inside the
    daemon's first plan. In a fresh process: after ``kernels.load()``, planning every sample
    (with and without the discarded configurations) adds no signature to any kernel."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", _NO_NEW_SIGNATURES], capture_output=True,
                          text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "", "compiled after the warm-up:\n" + proc.stdout
