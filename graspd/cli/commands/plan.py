"""``graspd plan``: grasp regions, pairs and triplets on one image, as a summary or JSON."""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter
from typing import Any

from graspd.calibration import Calibration
from graspd.config import load_config
from graspd.draw.plan import write_annotated
from graspd.errors import InputError
from graspd.plan import PairKind, Plan
from graspd.planner.pipeline import STAGES, plan_image
from graspd.samples import SAMPLES, get_sample, sample_image_path
from graspd.vision.io import read_image


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "plan", help="plan grasps on one top-view image",
        description="Find an image's objects, their grasp regions and their two- and "
                    "three-finger force-closure grasps. With neither IMAGE nor --sample, list "
                    "the bundled sample images.")
    p.add_argument("image", nargs="?", metavar="IMAGE",
                   help="image file (PNG, JPEG, BMP, TIFF; grey or colour)")
    p.add_argument("--sample", metavar="NAME",
                   help="plan on a bundled sample image, at its own mm_per_px")
    p.add_argument("--config", metavar="F", help="configuration file (TOML)")
    p.add_argument("--mm-per-px", type=float, metavar="S",
                   help="image scale, millimetres per pixel (overrides the config)")
    p.add_argument("--beta-deg", type=float, metavar="B",
                   help="friction-cone half-angle in degrees (overrides the config)")
    p.add_argument("--json", action="store_true", help="print the plan as JSON")
    p.add_argument("--out", metavar="ANNOTATED.png",
                   help="also write the image with the plan drawn on it")
    p.add_argument("--top", type=int, metavar="N",
                   help="keep only the N best hand configurations")
    p.add_argument("--all", action="store_true",
                   help="keep discarded hand configurations in the JSON, with their flags")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.image is not None and args.sample is not None:
        raise InputError("plan: give an IMAGE or --sample NAME, not both")
    if args.image is None and args.sample is None:
        print(list_samples(), end="")
        return 0
    overrides: dict[str, Any] = {"planner.beta_deg": args.beta_deg}
    mm_per_px = args.mm_per_px
    if args.sample is not None:
        path = sample_image_path(args.sample)
        if mm_per_px is None:
            mm_per_px = get_sample(args.sample).mm_per_px
    else:
        path = args.image
    if mm_per_px is not None:  # a given scale replaces any homography of the config
        overrides.update({"calibration.mm_per_px": mm_per_px, "calibration.homography": [],
                          "calibration.origin_px": [0.0, 0.0]})
    if args.top is not None and args.top < 0:
        raise InputError(f"plan: --top must be 0 or more, not {args.top}")
    cfg = load_config(args.config, overrides)
    loaded = read_image(path, cfg.vision.max_image_px)
    cal = loaded.calibration_for(Calibration.from_config(cfg.calibration))
    plan = plan_image(loaded.grey, cfg, path=str(path), calibration=cal, keep_all=args.all)
    plan.notes[:0] = loaded.notes
    if args.top is not None:
        plan.configurations = plan.configurations[:args.top]
    if args.out:
        write_annotated(args.out, loaded.grey, plan)
    if args.json:
        print(json.dumps(plan.to_json()))
    else:
        print(summary(plan), end="")
    return 0


def list_samples() -> str:
    """The bundled samples, one a line: name, mm_per_px, description."""
    width = max(len(n) for n in SAMPLES)
    lines = ["bundled samples (graspd plan --sample NAME):"]
    lines += [f"  {s.name:<{width}}  {s.mm_per_px:g} mm/px  {s.description}"
              for s in SAMPLES.values()]
    return "\n".join(lines) + "\n"


def summary(plan: Plan) -> str:
    """A short readable account of a plan: per object its regions and grasps, then why
    candidates were dropped, the notes and the stage times."""
    lines = [f"{plan.path or 'image'}: {plan.width}x{plan.height} px, "
             f"{plan.calibration.mm_per_px:g} mm/px, beta {plan.params.get('beta_deg', 0):g} deg"]
    if not plan.objects:
        lines.append("no object found")
    for obj in plan.objects:
        head = (f"object {obj.id}: area {obj.area_mm2:.0f} mm2, semi-axes "
                f"{obj.semi_axes_mm[0]:.1f} x {obj.semi_axes_mm[1]:.1f} mm, "
                f"{len(obj.contours) - 1} hole(s)")
        if obj.touches_border:
            lines.append(head + "; touches the image border, not planned")
            continue
        n = sum(r.object == obj.id for r in plan.regions)
        pairs = [p for p in plan.pairs if p.object == obj.id]
        triplets = [t for t in plan.triplets if t.object == obj.id]
        kinds = Counter(p.kind for p in pairs)
        lines.append(head)
        lines.append(f"  regions  {n}")
        lines.append(f"  pairs    {len(pairs)} of {math.comb(n, 2)}"
                     + (f" ({kinds[PairKind.SQUEEZE]} squeeze, {kinds[PairKind.EXPAND]} expand)"
                        if pairs else "") + _best(pairs))
        lines.append(f"  triplets {len(triplets)} of {math.comb(n, 3)}" + _best(triplets))
        ranked = [c for c in plan.configurations if c.object == obj.id and c.rank > 0]
        lines.append(f"  hand     {len(ranked)} configuration(s)" + (
            f", best #{ranked[0].rank} Q {ranked[0].Q:.3f} ({ranked[0].source}, spread "
            f"{ranked[0].spread_deg:.1f} deg, tolerance {ranked[0].tolerance_mm:.1f} mm)"
            if ranked else ""))
    if plan.rejections:
        lines.append("rejections:")
        for stage, counts in plan.rejections.items():
            lines.append(f"  {stage}: " + ", ".join(f"{reason} {k}" for reason, k in
                                                     sorted(counts.items())))
    lines += [f"note: {note}" for note in plan.notes if note != "no object found"]
    lines.append("timings (ms): " + "  ".join(
        f"{s} {plan.timings_ms.get(s, 0.0):.2f}" for s in (*STAGES, "total")))
    return "\n".join(lines) + "\n"


def _best(grasps: list[Any]) -> str:
    return f", best epsilon {max(g.epsilon for g in grasps):.3f}" if grasps else ""
