"""Annotated pictures of a plan, in the style of the paper's figures 12 to 15.

The plan is drawn over the input frame: contours thin, grasp regions thick with their inward
normals as short arrows, and the best hand configuration (``top``, default 1) with its palm,
fingers, fingertips and focus. ``everything`` adds every pair (a line between its contacts),
every triplet (contacts joined to their focus) and every ranked configuration. Each layer is
its own function; each returns the legend :class:`Mark` s of what it drew, so the legend
explains every mark. Rank labels are placed where they cover nothing (:mod:`labels`); Q is
printed with as many digits as it takes to tell the drawn ranks apart, and the legend says
that lower is better. A plan with nothing to grasp says the dominant reason on the picture; a
scale bar gives millimetres.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Protocol, TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray

from graspd.config.files import write_atomic
from graspd.draw.hand import closing_directions, draw_configuration, rank_colour, ranked
from graspd.draw.labels import Label, drawn_mask, place_labels
from graspd.draw.legend import TEXT, Colour, Image, Mark, draw_legend
from graspd.errors import InputError
from graspd.plan import Configuration, Plan

SHIFT = 4  # OpenCV fixed-point bits: coordinates drawn to 1/16 pixel
CONTOUR: Colour = (200, 160, 0)
BORDER_OBJECT: Colour = (90, 90, 90)
REGION: Colour = (40, 200, 40)
NORMAL: Colour = (0, 120, 255)
PAIR: Colour = (0, 215, 255)
TRIPLET: Colour = (255, 60, 220)
FOCUS: Colour = (0, 0, 230)
PART: Colour = (220, 220, 220)  # the legend's neutral colour for the parts of a configuration
EXECUTED: Colour = (0, 255, 255)
MEASURED: Colour = (0, 0, 255)
WARN: Colour = (80, 180, 255)
PART_MARKS = (Mark("box", PART, "palm"), Mark("line", PART, "finger: pivot to contact"),
              Mark("ring", PART, "fingertip at its planned contact"),
              Mark("cross", PART, "configuration focus"))
STAGE_ORDER = ("vision", "regions", "pairs", "triplets", "hand")
SCALE_BAR_MM = (1, 2, 5, 10, 20, 50, 100, 200, 500)


class _Graded(Protocol):
    @property
    def epsilon(self) -> float: ...


_G = TypeVar("_G", bound=_Graded)


def draw_plan(image: NDArray[np.generic], plan: Plan, *, top: int = 1, everything: bool = False,
              executed: Configuration | None = None,
              measured_mm: Mapping[str, NDArray[np.float64]] | None = None) -> Image:
    """The frame (grey or BGR) with the plan drawn on it, as a new BGR image (wider than the
    frame when the legend needs a panel of its own to hide nothing).

    ``executed`` (with ``measured_mm``: finger name -> where it really stopped, table mm) adds
    the configuration that ran and its measured contacts, as ``graspd demo`` shows them.
    """
    canvas = to_bgr(image)
    base = canvas.copy()
    scale = line_scale(canvas)
    marks: list[Mark] = []
    marks += draw_contours(canvas, plan, scale)
    marks += draw_regions(canvas, plan, scale)
    if everything:
        marks += draw_pairs(canvas, plan, scale, len(plan.pairs))
        marks += draw_triplets(canvas, plan, scale, len(plan.triplets))
    configs = [c for c in ranked(plan, len(plan.configurations) if everything else top)
               if executed is None or c.rank != executed.rank]  # drawn once, as executed
    cmarks, labels = draw_ranked(canvas, plan, configs)
    marks += cmarks
    if executed is not None:
        marks += draw_measured(canvas, plan, executed, measured_mm or {}, labels)
    if configs or executed is not None:
        marks += PART_MARKS
    why = nothing_graspable(plan)
    occupied = drawn_mask(canvas, base)
    if why:
        marks.append(Mark("text", WARN, why))
    draw_scale_bar(canvas, plan, scale, occupied)
    occupied = drawn_mask(canvas, base)
    # Labels first (they must stay clear of the drawing), then the legend clear of both.
    for x, y, w, h in place_labels(canvas, labels, occupied, scale):
        occupied[y:y + h, x:x + w] = True
    canvas, *_ = draw_legend(canvas, marks, scale, occupied)
    return canvas


def write_annotated(path: str | Path, image: NDArray[np.generic], plan: Plan, *, top: int = 1,
                    everything: bool = False) -> Path:
    """Draw the plan and write it to ``path`` (format from the extension); the path."""
    p = Path(path)
    write_image(p, draw_plan(image, plan, top=top, everything=everything))
    return p


def write_image(p: Path, canvas: Image, who: str = "annotate") -> None:
    """Encode ``canvas`` by the extension of ``p`` and write it atomically; a failure is a
    one-line :class:`InputError` starting with ``who``."""
    try:
        ok, data = cv2.imencode(p.suffix or ".png", canvas)
    except cv2.error:
        ok = False
    if not ok:
        raise InputError(f"{who}: cannot encode an image as {p.suffix or '(no extension)'}"
                         f" for {p}; use .png or .jpg")
    write_atomic(p, data.tobytes(), who)


def to_bgr(image: NDArray[np.generic]) -> Image:
    """A BGR uint8 copy of a grey or BGR(A) frame."""
    a = np.asarray(image)
    if a.dtype != np.uint8:
        a = np.clip(a.astype(float), 0, 255).astype(np.uint8)
    if a.ndim == 2:
        return np.asarray(cv2.cvtColor(a, cv2.COLOR_GRAY2BGR))
    if a.shape[2] == 4:
        return np.asarray(cv2.cvtColor(a, cv2.COLOR_BGRA2BGR))
    return np.array(a[:, :, :3], dtype=np.uint8)


def line_scale(canvas: Image) -> int:
    """Line widths grow with the picture so they stay visible on large frames."""
    return max(1, round(max(canvas.shape[:2]) / 640))


def _fixed(points_px: NDArray[np.float64]) -> NDArray[np.int32]:
    return np.asarray(np.round(np.asarray(points_px) * (1 << SHIFT)), dtype=np.int32)


def _line(canvas: Image, a: NDArray[np.float64], b: NDArray[np.float64], colour: Colour,
          width: int) -> None:
    fa, fb = _fixed(a), _fixed(b)
    cv2.line(canvas, (int(fa[0]), int(fa[1])), (int(fb[0]), int(fb[1])), colour, width,
             cv2.LINE_AA, SHIFT)


def _dot(canvas: Image, p: NDArray[np.float64], radius: int, colour: Colour) -> None:
    fp = _fixed(p)
    cv2.circle(canvas, (int(fp[0]), int(fp[1])), radius << SHIFT, colour, -1, cv2.LINE_AA,
               SHIFT)


# -- layers: each draws and returns its legend marks -------------------------------------------

def draw_contours(canvas: Image, plan: Plan, scale: int = 1) -> list[Mark]:
    """Every contour; objects cut by the border (not planned on) in grey."""
    for obj in plan.objects:
        colour = BORDER_OBJECT if obj.touches_border else CONTOUR
        rings = [_fixed(c.points_px).reshape(-1, 1, 2) for c in obj.contours]
        cv2.polylines(canvas, rings, True, colour, scale, cv2.LINE_AA, SHIFT)
    planned = sum(not o.touches_border for o in plan.objects)
    marks = []
    if planned:
        marks.append(Mark("line", CONTOUR, f"object outline ({planned} planned)"))
    if planned < len(plan.objects):
        marks.append(Mark("line", BORDER_OBJECT,
                          f"touches the border, not planned ({len(plan.objects) - planned})"))
    return marks


def draw_regions(canvas: Image, plan: Plan, scale: int = 1) -> list[Mark]:
    """Grasp regions drawn thick, each with its inward normal as a short arrow."""
    cal = plan.calibration
    arrow_px = 10.0 * scale
    for r in plan.regions:
        ends = cal.mm_to_px(np.stack([r.start_mm, r.end_mm]))
        _line(canvas, ends[0], ends[1], REGION, 3 * scale)
        mid_mm = (r.start_mm + r.end_mm) / 2
        mid = cal.mm_to_px(mid_mm.reshape(1, 2))[0]
        n_px = cal.vec_mm_to_px(mid_mm.reshape(1, 2), r.normal.reshape(1, 2))[0]
        tip = _fixed(mid + arrow_px * n_px)
        base = _fixed(mid)
        cv2.arrowedLine(canvas, (int(base[0]), int(base[1])), (int(tip[0]), int(tip[1])),
                        NORMAL, scale, cv2.LINE_AA, SHIFT, 0.35)
    if not plan.regions:
        return []
    return [Mark("thick", REGION, f"grasp region ({len(plan.regions)})"),
            Mark("arrow", NORMAL, "inward normal of a region")]


def draw_pairs(canvas: Image, plan: Plan, scale: int = 1, limit: int = 80) -> list[Mark]:
    """Each pair (the ``limit`` best by epsilon) as a thin line joining its contacts."""
    shown = _best(plan.pairs, limit)
    for p in shown:
        c = plan.calibration.mm_to_px(p.contacts_mm)
        _line(canvas, c[0], c[1], PAIR, scale)
        for q in c:
            _dot(canvas, q, 2 * scale, PAIR)
    return [Mark("line", PAIR, f"2-finger grasp, contact to contact ({_count(shown, plan.pairs)})")
            ] if shown else []


def draw_triplets(canvas: Image, plan: Plan, scale: int = 1, limit: int = 8) -> list[Mark]:
    """The ``limit`` best triplets: contacts joined to their focus."""
    shown = _best(plan.triplets, limit)
    for t in shown:
        c = plan.calibration.mm_to_px(t.contacts_mm)
        f = plan.calibration.mm_to_px(t.focus_mm.reshape(1, 2))[0]
        for q in c:
            _line(canvas, q, f, TRIPLET, scale)
            _dot(canvas, q, 3 * scale, TRIPLET)
        _dot(canvas, f, 3 * scale, FOCUS)
    if not shown:
        return []
    return [Mark("line", TRIPLET,
                 f"3-finger grasp, contacts to focus ({_count(shown, plan.triplets)})"),
            Mark("dot", FOCUS, "focus of a 3-finger grasp")]


def draw_ranked(canvas: Image, plan: Plan, configs: Sequence[Configuration]
                ) -> tuple[list[Mark], list[Label]]:
    """The configurations (best drawn last, on top), their legend lines and rank labels."""
    if not configs:
        return [], []
    digits = q_digits([c.Q for c in configs])
    anchors = {}
    for c in reversed(configs):
        anchors[c.rank] = draw_configuration(canvas, plan, c, rank_colour(c.rank))
    n_ranked = sum(c.rank > 0 for c in plan.configurations)
    marks = [Mark("text", TEXT, f"hand configurations: {len(configs)} of {n_ranked} drawn; "
                                "Q: lower is better")]
    marks += [Mark("swatch", rank_colour(c.rank),
                   f"#{c.rank}  Q {c.Q:.{digits}f}  {c.source}, spread {c.spread_deg:.0f} deg"
                   + ("" if c.reachable else ", unreachable")) for c in configs]
    labels = [Label(f"#{c.rank}", anchors[c.rank], rank_colour(c.rank)) for c in configs]
    return marks, labels


def draw_measured(canvas: Image, plan: Plan, c: Configuration,
                  measured_mm: Mapping[str, NDArray[np.float64]], labels: list[Label]
                  ) -> list[Mark]:
    """The executed configuration, and a cross where each finger really stopped."""
    anchor = draw_configuration(canvas, plan, c, EXECUTED)
    labels.append(Label(f"executed #{c.rank}", anchor, EXECUTED))
    marks = [Mark("swatch", EXECUTED, f"executed #{c.rank}  Q {c.Q:.3f} (lower is better)")]
    cal = plan.calibration
    for p_mm in measured_mm.values():
        q = cal.mm_to_px(np.asarray(p_mm, dtype=float).reshape(1, 2))[0]
        cv2.drawMarker(canvas, (round(float(q[0])), round(float(q[1]))), MEASURED,
                       cv2.MARKER_CROSS, 12, 2, cv2.LINE_AA)
    if measured_mm:
        marks.append(Mark("cross", MEASURED, "where each finger stopped (measured)"))
    return marks


def measured_contacts(c: Configuration, fingers: Mapping[str, Mapping[str, float]]
                      ) -> dict[str, NDArray[np.float64]]:
    """Each finger's measured stop in table mm: its pivot plus the reached extension along k."""
    k = closing_directions(c)
    pivots = np.asarray(c.contacts_mm, dtype=float) - np.asarray(c.extensions_mm)[:, None] * k
    out = {}
    for i, name in enumerate(("F1", "F2", "F3")[:len(k)]):
        reached = fingers.get(name)
        if reached is not None and reached.get("extension_mm") is not None:
            out[name] = pivots[i] + float(reached["extension_mm"]) * k[i]
    return out


def draw_scale_bar(canvas: Image, plan: Plan, scale: int, occupied: NDArray[np.bool_]
                   ) -> None:
    """A bar of a round number of mm, about a fifth of the picture wide, in the emptiest
    bottom corner; measured through the calibration at that place."""
    H, W = canvas.shape[:2]
    cal = plan.calibration
    target_px = W / 5
    mm_per_px = cal.mm_per_px
    length_mm = min(SCALE_BAR_MM, key=lambda v: abs(v / mm_per_px - target_px))
    margin = 10 * scale
    y = H - margin
    best: tuple[int, int, NDArray[np.float64]] | None = None  # (x, occupied pixels, end)
    for x0 in (margin, None):
        # Its length in pixels where it lies: through the calibration, homography included.
        xs = x0 if x0 is not None else W - margin - int(length_mm / mm_per_px)
        start = cal.px_to_mm(np.array([[float(xs), float(y)]]))[0]
        end_px = cal.mm_to_px((start + np.array([length_mm, 0.0])).reshape(1, 2))[0]
        box = occupied[max(0, y - 20 * scale):H, max(0, xs):min(W, int(end_px[0]) + 1)]
        cost = int(box.sum())
        if best is None or cost < best[1]:
            best = (xs, cost, end_px)
    assert best is not None
    xs, _, end_px = best
    a, b = (xs, y), (round(float(end_px[0])), round(float(end_px[1])))
    for colour, width in (((0, 0, 0), 5 * scale), (TEXT, 2 * scale)):
        cv2.line(canvas, a, b, colour, width, cv2.LINE_AA)
        for p in (a, b):
            cv2.line(canvas, (p[0], p[1] - 5 * scale), (p[0], p[1] + 2 * scale), colour,
                     max(1, width // 2), cv2.LINE_AA)
    text = f"{length_mm} mm"
    org = (a[0], y - 8 * scale)
    cv2.putText(canvas, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, (0, 0, 0),
                3 * scale, cv2.LINE_AA)
    cv2.putText(canvas, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, TEXT, scale,
                cv2.LINE_AA)


def q_digits(values: Sequence[float], lo: int = 2, hi: int = 6) -> int:
    """The fewest decimals (lo..hi) that print different values differently."""
    distinct = len(set(values))
    for d in range(lo, hi + 1):
        if len({f"{v:.{d}f}" for v in values}) == distinct:
            return d
    return hi


def nothing_graspable(plan: Plan) -> str | None:
    """Why there is no configuration to draw (the dominant rejection), or None when there is."""
    if any(c.rank > 0 for c in plan.configurations):
        return None
    if not plan.objects:
        return "nothing graspable: no object found"
    if all(o.touches_border for o in plan.objects):
        return "nothing graspable: every object touches the image border"
    for stage in reversed(STAGE_ORDER):
        counts = plan.rejections.get(stage)
        if counts:
            reason, n = max(counts.items(), key=lambda kv: kv[1])
            total = sum(counts.values())
            return f"nothing graspable: {stage} stage rejected {n} of {total} for {reason}"
    return "nothing graspable: no grasp regions or grasps found"


def legend_lines(plan: Plan, *, top: int = 1, everything: bool = False) -> list[str]:
    """The legend's text, as ``draw_plan`` writes it."""
    canvas = np.zeros((plan.height or 1, plan.width or 1, 3), np.uint8)
    marks: list[Mark] = []
    marks += draw_contours(canvas, plan)
    marks += draw_regions(canvas, plan)
    if everything:
        marks += draw_pairs(canvas, plan, 1, len(plan.pairs))
        marks += draw_triplets(canvas, plan, 1, len(plan.triplets))
    configs = ranked(plan, len(plan.configurations) if everything else top)
    marks += draw_ranked(canvas, plan, configs)[0]
    if configs:
        marks += PART_MARKS
    why = nothing_graspable(plan)
    if why:
        marks.append(Mark("text", WARN, why))
    return [m.text for m in marks]


def _count(shown: Sequence[object], every: Sequence[object]) -> str:
    return f"{len(every)}" if len(shown) == len(every) else f"best {len(shown)} of {len(every)}"


def _best(grasps: Sequence[_G], limit: int) -> list[_G]:
    return sorted(grasps, key=lambda g: -g.epsilon)[:max(0, limit)]
