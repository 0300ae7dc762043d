"""``graspd bench``: the quick run's JSON and tables, and the baseline against the region method."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from graspd.bench import metrics, plot
from graspd.bench import report as output
from graspd.bench import run as bench
from graspd.calibration import Calibration
from graspd.cli.main import main
from graspd.config import Config
from graspd.plan import Configuration, Plan
from graspd.planner.baseline import baseline_objects
from graspd.planner.pipeline import plan_image
from graspd.vision.render import render_polygons, signed_area

STAGE_KEYS = [f"{s}_ms" for s in metrics.STAGES]
COUNT_KEYS = ["regions", "pairs", "possible_pairs", "triplets", "possible_triplets",
              "configurations"]


@pytest.fixture(scope="module")
def quick_json(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    md = out.with_suffix(".md")
    assert main(["bench", "--quick", "--json", str(out), "--markdown", str(md)]) == 0
    data = json.loads(out.read_text())
    data["_markdown"] = md.read_text()
    return data


@pytest.mark.subprocess
def test_quick_json_has_every_figure_with_sane_types(quick_json: dict) -> None:
    assert set(quick_json["samples"]) == {bench.QUICK_SAMPLE}
    s = quick_json["samples"][bench.QUICK_SAMPLE]
    for key in [*STAGE_KEYS, "synthesis_ms", *(f"{k}_p90" for k in STAGE_KEYS)]:
        assert isinstance(s[key], float) and s[key] >= 0, key
    assert s["total_ms"] >= s["vision_ms"]
    for key in COUNT_KEYS:
        assert isinstance(s[key], int) and s[key] >= 0, key
    n = s["regions"]
    assert n >= 3
    assert s["possible_pairs"] == math.comb(n, 2) and s["possible_triplets"] == math.comb(n, 3)
    assert s["pairs"] <= s["possible_pairs"] and s["triplets"] <= s["possible_triplets"]
    assert isinstance(s["baseline_ms"], float) and s["baseline_ms"] > 0
    assert isinstance(s["baseline_ratio"], float) and s["baseline_ratio"] > 0
    assert isinstance(s["epsilon_ratio"], float) and 0 < s["epsilon_ratio"] <= 1.5
    b = s["baseline"]
    assert b["points"] > 0 and b["triplets_possible"] == math.comb(b["points"], 3)
    assert 0 <= b["triplets_pruned"] <= b["triplets_possible"] - b["triplets_fc"]
    assert b["spacing_mm"] == Config().planner.min_region_mm * bench.BASELINE_SPACING
    # the hand's share of the baseline: one of its triplets, so no better than the best
    assert 0 < b["best_hand_triplet_epsilon"] <= b["best_triplet_epsilon"]
    assert b["epsilon_ratio_hand_baseline"] == pytest.approx(
        b["region_best_configuration_epsilon"] / b["best_hand_triplet_epsilon"], abs=1e-3)
    assert s["width"] == 640 and s["height"] == 480 and s["runs"] == 1


def test_quick_json_has_machine_scaling_and_targets(quick_json: dict) -> None:
    m = quick_json["machine"]
    assert isinstance(m["cpu"], str) and m["cpu"]
    assert isinstance(m["cores"], int) and m["cores"] >= 1
    assert m["python"].count(".") == 2 and m["numpy"] == np.__version__
    assert set(m["env"]) >= {"OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"}
    sweep = quick_json["scaling"]
    regions = [row["regions"] for row in sweep["regions"]]
    assert regions == sorted(regions) and regions[0] >= 6  # more spikes, more regions
    sizes = [(row["width"], row["height"]) for row in sweep["image_size"]]
    assert sizes == list(bench.IMAGE_SIZES[:2])
    for row in sweep["regions"] + sweep["image_size"]:
        assert all(isinstance(row[k], float) for k in STAGE_KEYS)
    # the same object at two sizes: the same regions, found on either frame
    assert len({row["regions"] for row in sweep["image_size"]}) == 1
    assert set(quick_json["targets"]) >= {"total_640x480_within_5ms", "baseline_ratio_ge_100",
                                          "epsilon_ratio_ge_0_9"}


def test_quick_markdown_has_the_papers_tables(quick_json: dict) -> None:
    md = quick_json["_markdown"]
    s = quick_json["samples"][bench.QUICK_SAMPLE]
    assert "Table 1 — pairs" in md and "Table 2 — triplets" in md
    assert f"{s['pairs']} out of {s['possible_pairs']}" in md
    assert f"{s['triplets']} out of {s['possible_triplets']}" in md
    assert quick_json["machine"]["cpu"] in md


def test_summary_has_table_2_the_hand_ratios_and_the_targets() -> None:
    report = bench.run_bench(Config(), quick=True, scaling=False)
    text = output.format_summary(report)
    f = report.samples[0]
    assert f.baseline is not None
    ratio = f.baseline.ratios()["epsilon_ratio_configurations"]
    assert "Table 2 — triplets" in text and "Table 1" not in text
    assert f"{f.triplets} out of {f.possible_triplets}" in text
    assert (f"{ratio:.3f}" if ratio is not None else "–") in text
    assert "Targets" in text and "planner.contacts = refined" in text


def test_timings_median_and_p90_of_stage_sums() -> None:
    t = metrics.Timings([{"vision": v, "regions": 1.0} for v in (1.0, 2.0, 3.0, 4.0, 10.0)])
    assert t.median("vision") == 3.0
    assert t.median("vision", "regions") == 4.0
    assert t.p90("vision") == pytest.approx(4.0 + 0.6 * 6.0)  # linear between 4 and 10


def test_star_polygon_orientation_and_size() -> None:
    star = bench.star_polygon(5, 100.0, 60.0, (0.0, 0.0))
    assert star.shape == (10, 2)
    assert signed_area(star) > 0  # material on the left (graspd.plan)
    r = np.hypot(star[:, 0], star[:, 1])
    assert r[::2] == pytest.approx(100.0) and r[1::2] == pytest.approx(60.0)


def test_star_sweep_gives_two_regions_a_spike() -> None:
    cfg = Config()
    for n in (4, 9):
        img, s = bench.render_star(n, 640, 480)
        plan = plan_image(img, bench.with_scale(cfg, s))
        assert len(plan.regions) == 2 * n


def hexagon_plan() -> tuple[Plan, Config]:
    cfg = bench.with_scale(Config(), 0.5)
    r = 60.0
    t = np.radians(np.arange(6) * 60.0)
    ring = np.column_stack([160 + r * np.cos(t), 120 + r * np.sin(t)])
    img = render_polygons([[ring]], Calibration.from_scale(0.5), 640, 480)
    return plan_image(img, cfg), cfg


def test_baseline_and_region_method_agree_on_a_hexagon() -> None:
    plan, cfg = hexagon_plan()
    assert len(plan.regions) == 6
    (res,) = baseline_objects(plan.objects, cfg.planner)
    assert res.best_pair is not None and res.best_triplet is not None
    # Independent truth for the pair: two opposite face centres, closed form (see
    # test_baseline_bruteforce): k sin b cos b / sqrt(k^2 + cos^2 b), k = apothem / scale.
    b = math.radians(cfg.planner.beta_deg)
    k = 60.0 * math.cos(math.pi / 6) / (2 * math.sqrt(5 / 24) * 60.0)
    antipodal = k * math.sin(b) * math.cos(b) / math.sqrt(k * k + math.cos(b) ** 2)
    region_pair = max(p.epsilon for p in plan.pairs)
    region_triplet = max(t.epsilon for t in plan.triplets)
    assert region_pair == pytest.approx(antipodal, rel=0.02)
    # brute force over pairs 1 mm apart finds the same pair; over triplets 6 mm apart, the
    # region triplet (alternate faces, centred focus) is within 10 % of its best
    (fine,) = baseline_objects(plan.objects, cfg.planner, spacing_mm=1.0, triplets=False)
    assert fine.best_pair is not None and fine.triplets_possible == 0
    assert fine.best_pair.epsilon == pytest.approx(region_pair, rel=0.01)
    assert 0.9 <= region_triplet / res.best_triplet.epsilon <= 1.02


def test_plot_writes_a_png_or_says_matplotlib_is_missing(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    png = tmp_path / "scaling.png"
    code = main(["bench", "--quick", "--no-baseline", "--plot", str(png)])
    if plot.plot_available():
        assert code == 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    else:
        assert code == 1 and "matplotlib" in capsys.readouterr().err and not png.exists()


def test_bad_arguments_are_one_line_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--quick", "--sample", "no-such-thing", "--no-scaling"]) == 1
    err = capsys.readouterr().err
    assert "no sample 'no-such-thing'" in err and err.count("\n") == 1
    assert main(["bench", "--runs", "0"]) == 1


def test_configuration_epsilon_uses_each_fingers_region_normal() -> None:
    plan, cfg = hexagon_plan()
    assert plan.triplets
    confs = []
    for i, t in enumerate(plan.triplets):
        for feasible in (True, False):
            confs.append(Configuration(
                object=t.object, source="triplet", index=i, thumb=0, spread_deg=60.0,
                extensions_mm=(100.0, 100.0, 100.0), wrist_x_mm=0.0, wrist_y_mm=0.0,
                theta_deg=0.0, contacts_mm=t.contacts_mm[[2, 0, 1]], focus_mm=t.focus_mm,
                FL=0.0, FE=0.0, CD=0.0, Q=0.0, feasible=feasible))
    plan.configurations = confs
    got = metrics.configuration_epsilons(plan, cfg)
    # the same contacts in another finger order: each triplet's own epsilon, infeasible skipped
    assert got == pytest.approx([t.epsilon for t in plan.triplets], rel=1e-9)
