"""``graspd bench`` output: the report as JSON (for comparing commits) and as markdown tables."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from graspd.bench.metrics import (
    STAGES,
    SYNTHESIS_STAGES,
    TARGET_BASELINE_RATIO,
    TARGET_EPSILON_RATIO,
    TARGET_SYNTHESIS_MAX_REGIONS,
    TARGET_TOTAL_MS,
    BenchReport,
    SampleFigures,
    Timings,
    rounded,
    targets,
)

BENCH_VERSION = 1


# The paper's Tables 1 and 2 (C++, Celeron 800 MHz, seconds converted to ms), keyed by the
# bundled sample of the same kind: (image ms, regions, region ms, found, out of, search ms).
PAPER_TABLE1 = {"scissors": (30.0, 19, 4.4, 20, 171, 0.7), "nut": (9.0, 8, 2.4, 6, 28, 0.1),
                "salamander": (38.0, 16, 5.0, 5, 120, 0.5), "ponce": (20.0, 26, 5.6, 26, 325, 0.6)}
PAPER_TABLE2 = {"nut": (20.0, 12, 3.5, 32, 70, 23.6), "ponce": (20.0, 26, 5.6, 26, 690, 182.5),
                "pincers": (19.0, 22, 3.0, 24, 430, 129.5),
                "rabbit": (22.0, 26, 5.6, 28, 696, 209.2)}


def figures_json(f: SampleFigures) -> dict[str, Any]:
    """Every figure of one frame: medians, p90s, counts, and the baseline's."""
    t = f.timings
    out: dict[str, Any] = {"width": f.width, "height": f.height,
                           "mm_per_px": round(f.mm_per_px, 6), "runs": len(t.runs)}
    for s in STAGES:
        out[f"{s}_ms"] = rounded(t.median(s))
    out["synthesis_ms"] = rounded(t.median(*SYNTHESIS_STAGES))
    for s in STAGES:
        out[f"{s}_ms_p90"] = rounded(t.p90(s))
    out["synthesis_ms_p90"] = rounded(t.p90(*SYNTHESIS_STAGES))
    out.update(regions=f.regions, pairs=f.pairs, possible_pairs=f.possible_pairs,
               triplets=f.triplets, possible_triplets=f.possible_triplets,
               configurations=f.configurations)
    b = f.baseline
    ratios = b.ratios() if b else {}
    out["baseline_ms"] = rounded(b.baseline_ms) if b else None
    for key in ("baseline_ratio", "baseline_ratio_with_hand", "epsilon_ratio"):
        out[key] = rounded(ratios.get(key))
    if b:
        out["baseline"] = {
            "spacing_mm": b.spacing_mm, "points": b.points, "dropped_not_flat": b.dropped,
            "pairs_tested": b.pairs_tested, "pairs_fc": b.pairs_fc,
            "triplets_possible": b.triplets_possible, "triplets_pruned": b.triplets_pruned,
            "triplets_fc": b.triplets_fc, "method_ms": rounded(b.method_ms),
            "best_pair_epsilon": rounded(b.best_pair, 6),
            "best_triplet_epsilon": rounded(b.best_triplet, 6),
            "best_spanning_triplet_epsilon": rounded(b.best_spanning_triplet, 6),
            "region_best_pair_epsilon": rounded(b.region_best_pair, 6),
            "region_best_triplet_epsilon": rounded(b.region_best_triplet, 6),
            "region_best_configuration_epsilon": rounded(b.region_best_configuration, 6),
            "best_hand_triplet_epsilon": rounded(b.best_hand_triplet, 6),
            **{k: rounded(v) for k, v in ratios.items() if k.startswith("epsilon_ratio_")},
        }
    return out



def report_json(report: BenchReport) -> dict[str, Any]:
    """The whole report as JSON-ready data (``graspd bench --json``)."""
    return {
        "version": BENCH_VERSION, "date": report.date, "machine": report.machine,
        "runs": report.runs, "warmup": report.warmup, "quick": report.quick,
        "samples": {f.name: figures_json(f) for f in report.samples},
        "scaling": {"regions": [{"name": f.name, **figures_json(f)}
                                for f in report.scaling_regions],
                    "image_size": [{"name": f.name, **figures_json(f)}
                                   for f in report.scaling_size],
                    "baseline_spacing": [{"name": f.name, **figures_json(f)}
                                         for f in report.baseline_spacing]},
        "targets": targets(report),
        "notes": list(report.notes),
    }



# -- markdown ----------------------------------------------------------------------------------

def _ms(t: Timings, *stages: str) -> str:
    return f"{t.median(*stages):.2f} ({t.p90(*stages):.2f})"


def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def _num(x: float | None, fmt: str) -> str:
    return "–" if x is None else format(x, fmt)


BASELINE_HEAD = ["object", "s mm", "points", "FC pairs", "FC triplets", "baseline ms",
                 "method ms", "ratio", "ratio incl. hand", "ε region", "ε baseline", "ε ratio",
                 "pairs", "triplets", "spanning triplets", "hand", "ε hand-made",
                 "hand / hand-made"]


def _baseline_row(f: SampleFigures) -> list[str]:
    b = f.baseline
    assert b is not None
    q = b.ratios()
    return [f.name, f"{b.spacing_mm:g}", str(b.points), f"{b.pairs_fc}/{b.pairs_tested}",
            f"{b.triplets_fc}/{b.triplets_possible} ({b.triplets_pruned} pruned)",
            f"{b.baseline_ms:.1f}", f"{b.method_ms:.2f}", _num(q["baseline_ratio"], ".0f"),
            _num(q["baseline_ratio_with_hand"], ".0f"),
            f"{max(b.region_best_pair, b.region_best_triplet):.4f}",
            f"{max(b.best_pair, b.best_triplet):.4f}",
            *(_num(q[k], ".3f") for k in ("epsilon_ratio", "epsilon_ratio_pairs",
                                          "epsilon_ratio_triplets",
                                          "epsilon_ratio_spanning_triplets",
                                          "epsilon_ratio_configurations")),
            _num(b.best_hand_triplet, ".4f"), _num(q["epsilon_ratio_hand_baseline"], ".3f")]


def machine_line(m: dict[str, Any]) -> str:
    env = ", ".join(f"{k}={v}" for k, v in m["env"].items())
    load = "/".join(str(x) for x in m["load_avg"]) or "n/a"
    return (f"{m['cpu']}, {m['cores']} cores ({m['usable_cores']} usable, load {load}), "
            f"{m['os']}, Python {m['python']}, numpy {m['numpy']}, OpenCV {m['opencv']} "
            f"({m['opencv_threads']} threads); {env}")


def _header(report: BenchReport) -> list[str]:
    return [f"### graspd bench — {report.date}", "",
            f"Machine: {machine_line(report.machine)}", "",
            f"Times in ms, median (p90) of {report.runs} runs after {report.warmup} warm-up; "
            "image processing = segmentation + contours."]


def _table2(report: BenchReport) -> list[str]:
    return ["", "Table 2 — triplets (as the paper's Table 2), and the hand step", "",
            *_table(["object", "image processing", "regions", "time", "triplets", "time",
                     "hand", "configurations", "synthesis", "total"],
                    [[f.name, _ms(f.timings, "vision"), str(f.regions),
                      _ms(f.timings, "regions"), f"{f.triplets} out of {f.possible_triplets}",
                      _ms(f.timings, "triplets"), _ms(f.timings, "hand"), str(f.configurations),
                      _ms(f.timings, *SYNTHESIS_STAGES), _ms(f.timings, "total")]
                     for f in report.samples])]


def format_summary(report: BenchReport) -> str:
    """The short form (for the README): Table 2, the hand's epsilon ratios, the targets."""
    L = _header(report)
    if report.samples:
        L += _table2(report)
    based = [f for f in report.samples if f.baseline]
    if based:
        L += ["", "Best ε at the hand's own contacts / the baseline's best, and the time "
              "ratio baseline / synthesis incl. hand", ""]
        L += _table(["object", "s mm", "ε hand", "ε baseline", "ε ratio", "time ratio"],
                    [[f.name, f"{f.baseline.spacing_mm:g}",
                      _num(f.baseline.region_best_configuration, ".4f"),
                      f"{max(f.baseline.best_pair, f.baseline.best_triplet):.4f}",
                      _num(f.baseline.ratios()["epsilon_ratio_configurations"], ".3f"),
                      _num(f.baseline.ratios()["baseline_ratio_with_hand"], ".0f")]
                     for f in based if f.baseline is not None])
    return "\n".join(L + _targets(report)) + "\n"


def format_report(report: BenchReport) -> str:
    """The report as markdown: the paper's two tables, the baseline, the sweeps, the targets."""
    L = _header(report)
    if report.samples:
        L += ["", "Table 1 — pairs (as the paper's Table 1)", ""]
        L += _table(["object", "image", "image processing", "regions", "time", "pairs", "time"],
                    [[f.name, f"{f.width}x{f.height}", _ms(f.timings, "vision"), str(f.regions),
                      _ms(f.timings, "regions"), f"{f.pairs} out of {f.possible_pairs}",
                      _ms(f.timings, "pairs")] for f in report.samples])
        L += _table2(report)
    if report.samples:
        L += ["", "The paper's figures for the same kinds of object (C++ on a Celeron 800 MHz; "
              "its triplet counts are out of its own candidate count, not C(n, 3))", ""]
        L += _table(["table", "object", "image processing", "regions", "time", "found",
                     "time"],
                    [[t, name, f"{v[0]:g}", str(v[1]), f"{v[2]:g}", f"{v[3]} out of {v[4]}",
                      f"{v[5]:g}"] for t, table in (("1 pairs", PAPER_TABLE1),
                                                   ("2 triplets", PAPER_TABLE2))
                     for name, v in table.items()])
    based = [f for f in report.samples if f.baseline]
    if based:
        L += ["", "Brute-force baseline (every pair and triplet of contour samples; region "
              "method = regions + pairs + triplets)", ""]
        L += _table(BASELINE_HEAD, [_baseline_row(f) for f in based])
        L += ["", "ε ratio = best ε of any region-method grasp / best of any baseline grasp; "
              "then pairs / pairs, triplets / triplets, and triplets / the baseline's "
              "triplets whose normals positively span the plane (the class the paper's "
              "three-finger algorithm searches; the other triplets press two fingers on one "
              "face, which the hand step gets from pairs: the virtual finger and, with refined "
              "contacts, face tripods); hand = the best usable configuration's own three "
              "finger contacts / the baseline's best; ε hand-made = the best baseline "
              "triplet the hand makes and reaches (its kinematics and reachability, as the "
              "planner's triplets get them), and hand / hand-made = what the planner misses "
              "of the grasps the hand can make (the rest of the gap is the hand's)."]
    if report.baseline_spacing:
        L += ["", "The baseline at finer sample spacings (same frame)", ""]
        L += _table(BASELINE_HEAD, [_baseline_row(f) for f in report.baseline_spacing])
    for title, sweep in (("Scaling with the number of regions (stars, 640x480)",
                          report.scaling_regions),
                         ("Scaling with the image size (one sample, rescaled to fill the "
                          "same share of each frame)", report.scaling_size)):
        if not sweep:
            continue
        L += ["", title, ""]
        L += _table(["frame", "size", "regions", "pairs", "triplets", "vision", "regions",
                     "pairs", "triplets", "hand", "synthesis", "total"],
                    [[f.name, f"{f.width}x{f.height}", str(f.regions), str(f.pairs),
                      str(f.triplets)] + [f"{f.timings.median(s):.2f}" for s in STAGES[:5]]
                     + [f"{f.timings.median(*SYNTHESIS_STAGES):.2f}",
                        f"{f.timings.median('total'):.2f}"] for f in sweep])
    return "\n".join(L + _targets(report)) + "\n"


def _targets(report: BenchReport) -> list[str]:
    t = targets(report)
    L = ["", "Targets", "",
         f"- synthesis <= image processing up to {TARGET_SYNTHESIS_MAX_REGIONS} regions: "
         f"{_verdict(t['synthesis_le_vision_up_to_26_regions'], t['synthesis_misses'])}",
         f"- whole pipeline at 640x480 <= {TARGET_TOTAL_MS:g} ms: "
         f"{_verdict(t['total_640x480_within_5ms'], t['total_misses'])} (worst "
         f"{_num(t['total_640x480_ms_max'], '.2f')} ms)",
         f"- baseline >= {TARGET_BASELINE_RATIO:g}x slower than the synthesis incl. hand: "
         f"{_verdict(t['baseline_ratio_ge_100'], t['baseline_ratio_misses'])}"
         f" (least {_num(t['baseline_ratio_min'], '.0f')}x)",
         f"- best ε at the hand's own contacts >= {TARGET_EPSILON_RATIO:g} of the baseline's: "
         f"{_verdict(t['epsilon_ratio_ge_0_9'], t['epsilon_ratio_misses'])}"
         f" (least {_num(t['epsilon_ratio_min'], '.3f')})"]
    L += [f"- note: {n}" for n in report.notes]
    return L


def _verdict(ok: bool | None, misses: Sequence[str]) -> str:
    if ok is None:
        return "not measured"
    return "met" if ok else f"missed on {', '.join(misses)}"
