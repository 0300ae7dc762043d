"""Configuration: typed sections, strict TOML loading, command-line overrides.

Every tunable number lives in one of the frozen dataclasses below, with its unit in its name
and a one-line doc in the field metadata. Loading is strict: an unknown section or key, a value
of the wrong type or out of its range is a :class:`ConfigError` that names the key, so a typo
never silently falls back to a default. ``config/graspd.toml`` is rendered from these classes
(``render_toml``) and a test keeps the two identical.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from graspd.errors import ConfigError


def opt(
    default: Any,
    doc: str,
    lo: float | None = None,
    hi: float | None = None,
    choices: tuple[str, ...] | None = None,
) -> Any:
    """A config field with its one-line doc and its allowed range or choices."""
    meta = {"doc": doc, "lo": lo, "hi": hi, "choices": choices}
    if isinstance(default, list | dict):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class VisionConfig:
    """Segmentation and contour extraction."""

    polarity: str = opt(
        "auto", "object vs background: auto (border decides), dark or light objects",
        choices=("auto", "dark", "light"))
    threshold: str = opt(
        "otsu", "global Otsu, adaptive (uneven light) or a fixed grey level",
        choices=("otsu", "adaptive", "fixed"))
    fixed_level: int = opt(128, "grey level for threshold = fixed", 0, 255)
    adaptive_block_px: int = opt(51, "adaptive threshold neighbourhood (odd)", 3, 1001)
    adaptive_offset: float = opt(5.0, "adaptive threshold offset in grey levels", -255, 255)
    blur_px: float = opt(1.0, "Gaussian blur sigma before thresholding (0 = off)", 0, 20)
    open_px: int = opt(1, "morphological opening radius for noise removal (0 = off)", 0, 20)
    min_object_area_mm2: float = opt(40.0, "blobs smaller than this are noise", 0, 1e7)
    min_hole_area_mm2: float = opt(10.0, "holes smaller than this are filled", 0, 1e7)
    subpixel: bool = opt(True, "refine contour points to the grey-level edge")
    max_image_px: int = opt(4096, "larger images are downscaled to this longest side", 64, 20000)


@dataclass(frozen=True)
class CalibrationConfig:
    """Pixels to table millimetres."""

    mm_per_px: float = opt(0.5, "uniform scale, millimetres per pixel", 1e-4, 1e3)
    origin_px: list[float] = opt([0.0, 0.0], "pixel that is the table origin")
    homography: list[list[float]] = opt(
        [], "3x3 image-to-table homography (mm); empty = use mm_per_px and origin_px")


@dataclass(frozen=True)
class PlannerConfig:
    """Grasp regions, pairs and triplets (paper sections 3 and 4)."""

    beta_deg: float = opt(15.0, "friction-cone half-angle, beta = atan(mu)", 0.1, 45)
    alpha_deg: float = opt(12.0, "curvature threshold: k-angular bending below this is flat", 0.1, 90)
    k_mm: float = opt(2.0, "k-angular bending support, arc length each side", 0.05, 100)
    resample_mm: float = opt(0.5, "contour resampling step along the arc", 0.01, 50)
    min_region_mm: float = opt(6.0, "shortest grasp region kept", 0.1, 1000)
    max_turn_deg: float = opt(25.0, "a region is split where its accumulated turn exceeds this",
                              1, 360)
    max_regions: int = opt(400, "regions per object beyond this are dropped (shortest first)",
                           3, 100000)


@dataclass(frozen=True)
class HandModelConfig:
    """Which gripper the planner constrains grasps to (paper section 5)."""

    kind: str = opt("barrett", "hand model used to turn grasps into configurations",
                    choices=("barrett", "parallel_jaw"))


@dataclass(frozen=True)
class BarrettConfig:
    """The planar Barrett Hand model (DESIGN section 4)."""

    wrist_width_mm: float = opt(50.0, "distance between the F1 and F2 spread pivots", 1, 500)
    eta_mm: float = opt(101.0, "optimal finger extension (distal link square to a side)", 1, 500)
    extension_min_mm: float = opt(55.0, "shortest horizontal pivot-to-contact extension", 0, 500)
    extension_max_mm: float = opt(155.0, "longest horizontal pivot-to-contact extension", 1, 500)
    spread_min_deg: float = opt(0.0, "lowest spread angle", 0, 180)
    spread_max_deg: float = opt(180.0, "highest spread angle", 0, 180)


@dataclass(frozen=True)
class ParallelJawConfig:
    """A parallel-jaw gripper, the second hand model."""

    opening_min_mm: float = opt(0.0, "smallest jaw opening", 0, 1000)
    opening_max_mm: float = opt(85.0, "largest jaw opening", 1, 1000)
    finger_width_mm: float = opt(20.0, "width of each jaw pad along the region", 0.1, 500)


@dataclass(frozen=True)
class HandConfig:
    """The hand driver: which hand, over which transport."""

    model: str = opt("bh8-262", "hand protocol", choices=("bh8-262", "bh8-280"))
    fake: bool = opt(False, "drive an in-process protocol-faithful fake instead of a device")
    serial_port: str = opt("/dev/ttyS0", "BH8-262 serial device")
    baud: int = opt(9600, "BH8-262 serial rate", 600, 38400)
    can_interface: str = opt("socketcan", "python-can interface for the BH8-280")
    can_channel: str = opt("can0", "python-can channel for the BH8-280")
    can_bitrate: int = opt(1000000, "CAN bit rate", 10000, 1000000)
    host_id: int = opt(0, "CAN node id the host sends as (libbarrett 0, BHand API 6)", 0, 31)
    exchange_timeout_s: float = opt(0.5, "deadline for one request/reply exchange", 0.001, 60)
    init_deadline_s: float = opt(20.0, "deadline for HI (initialisation)", 0.1, 300)


@dataclass(frozen=True)
class CameraConfig:
    """Where frames come from."""

    source: str = opt("scene", "camera (OpenCV), replay (image files) or scene (synthetic)",
                      choices=("camera", "replay", "scene"))
    frame_timeout_s: float = opt(2.0, "a source silent this long is a camera fault", 0.05, 120)


@dataclass(frozen=True)
class SceneConfig:
    """The synthetic scene and fake world (demo and tests)."""

    sample: str = opt("nut", "bundled sample object placed on the table")


@dataclass(frozen=True)
class ArmConfig:
    """The arm that carries the hand."""

    kind: str = opt("fake", "fake (moves the hand in the fake world) or external (JSON lines)",
                    choices=("fake", "external"))


@dataclass(frozen=True)
class ExecutorConfig:
    """Grasp execution: deadlines and checks of each step."""

    step_deadline_s: float = opt(15.0, "deadline of each motion step", 0.1, 300)


@dataclass(frozen=True)
class DaemonConfig:
    """The service: control socket and planning mode."""

    socket: str = opt("/run/graspd/graspd.sock", "control socket path")


@dataclass(frozen=True)
class Config:
    """The whole configuration; each attribute is one ``[section]`` of the TOML file."""

    vision: VisionConfig = field(default_factory=VisionConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    hand_model: HandModelConfig = field(default_factory=HandModelConfig)
    barrett: BarrettConfig = field(default_factory=BarrettConfig)
    parallel_jaw: ParallelJawConfig = field(default_factory=ParallelJawConfig)
    hand: HandConfig = field(default_factory=HandConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    daemon: DaemonConfig = field(default_factory=DaemonConfig)


def _check_value(key: str, f: dataclasses.Field[Any], hint: Any, value: Any) -> Any:
    """Type- and range-check one value; return it converted to the field's type."""
    origin = typing.get_origin(hint)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config: {key} must be true or false, not {value!r}")
    elif hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"config: {key} must be an integer, not {value!r}")
    elif hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"config: {key} must be a number, not {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"config: {key} must be finite, not {value!r}")
    elif hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"config: {key} must be a string, not {value!r}")
    elif origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"config: {key} must be a list, not {value!r}")
        (inner,) = typing.get_args(hint)
        value = [_check_value(f"{key}[{i}]", f, inner, v) for i, v in enumerate(value)]
    elif origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"config: {key} must be a table, not {value!r}")
    elif isinstance(hint, types.UnionType | typing._UnionGenericAlias):  # type: ignore[attr-defined]
        # Only "X | None" is used; TOML has no null, so a present value is an X.
        (inner,) = [a for a in typing.get_args(hint) if a is not type(None)]
        value = _check_value(key, f, inner, value)
    lo, hi, choices = f.metadata.get("lo"), f.metadata.get("hi"), f.metadata.get("choices")
    if choices is not None and value not in choices:
        raise ConfigError(f"config: {key} = {value!r} is not one of {', '.join(choices)}")
    if isinstance(value, int | float) and not isinstance(value, bool):
        if lo is not None and value < lo:
            raise ConfigError(f"config: {key} = {value!r} is below its minimum {lo:g}")
        if hi is not None and value > hi:
            raise ConfigError(f"config: {key} = {value!r} is above its maximum {hi:g}")
    return value


def _build(cls: type[Any], table: Mapping[str, Any], where: str) -> Any:
    """Build a section dataclass from a TOML table, rejecting unknown keys."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in table.items():
        if key not in fields:
            raise ConfigError(f"config: unknown key {where}{key}")
        hint = hints[key]
        if dataclasses.is_dataclass(hint):
            if not isinstance(value, dict):
                raise ConfigError(f"config: [{where}{key}] must be a table")
            kwargs[key] = _build(hint, value, f"{where}{key}.")  # type: ignore[arg-type]
        else:
            kwargs[key] = _check_value(f"{where}{key}", fields[key], hint, value)
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        validate()
    return obj


def config_from_mapping(data: Mapping[str, Any]) -> Config:
    """Build and validate a :class:`Config` from parsed TOML."""
    return typing.cast(Config, _build(Config, data, ""))


def load_config(path: str | Path | None = None,
                overrides: Mapping[str, Any] | None = None) -> Config:
    """Load ``path`` (or the defaults when None), then apply ``{"section.key": value}`` overrides.

    Overrides are what command-line flags set; they go through the same checks as the file.
    """
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"config: no such file {p}") from None
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigError(f"config: cannot read {p}: {err}") from None
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"config: {p} is not valid TOML: {err}") from None
    for dotted, value in (overrides or {}).items():
        if value is None:
            continue
        *sections, key = dotted.split(".")
        node = data
        for s in sections:
            node = node.setdefault(s, {})
        node[key] = value
    return config_from_mapping(data)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    return str(value)


def render_toml(cfg: Config | None = None) -> str:
    """The configuration as commented TOML (what ``config/graspd.toml`` holds)."""
    cfg = cfg or Config()
    lines = ["# graspd configuration: every key, its default and its meaning.",
             "# Generated by `python -m graspd.config`; loading rejects unknown keys.", ""]

    def emit(obj: Any, name: str) -> None:
        lines.append(f"[{name}]")
        nested = []
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                nested.append((value, f"{name}.{f.name}"))
                continue
            doc = f.metadata.get("doc", "")
            rng = ""
            if f.metadata.get("choices"):
                rng = f" ({' | '.join(f.metadata['choices'])})"
            elif f.metadata.get("lo") is not None or f.metadata.get("hi") is not None:
                lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
                rng = f" [{'' if lo is None else f'{lo:g}'}..{'' if hi is None else f'{hi:g}'}]"
            lines.append(f"# {doc}{rng}")
            lines.append(f"{f.name} = {_toml_value(value)}")
        lines.append("")
        for value, sub in nested:
            emit(value, sub)

    for f in dataclasses.fields(cfg):
        emit(getattr(cfg, f.name), f.name)
    return "\n".join(lines)


if __name__ == "__main__":
    print(render_toml(), end="")
