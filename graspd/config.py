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
from graspd.kinematics import LinkModel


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
        "otsu", "global Otsu, adaptive (Otsu after flattening uneven light) or fixed",
        choices=("otsu", "adaptive", "fixed"))
    fixed_level: int = opt(128, "grey level for threshold = fixed", 0, 255)
    adaptive_degree: int = opt(
        2, "adaptive: polynomial degree of the fitted background illumination", 1, 4)
    min_contrast_grey: float = opt(
        12.0, "object/background grey difference below this means a blank frame", 0, 255)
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
    alpha_deg: float = opt(
        15.0, "flat below this k-angular bending (turn from back to forward k-chord)", 0.1, 90)
    k_mm: float = opt(1.5, "k-angular bending support, arc length each side", 0.05, 100)
    resample_mm: float = opt(0.5, "contour resampling step along the arc", 0.01, 50)
    min_region_mm: float = opt(5.0, "shortest grasp region kept", 0.1, 1000)
    max_turn_deg: float = opt(
        30.0, "a region is split so its contour direction spreads over at most this", 1, 360)
    max_regions: int = opt(400, "regions per object beyond this are dropped (shortest first)",
                           3, 100000)
    span_margin_deg: float = opt(
        2.0, "triplet normals must leave every angular gap at least this far from 0 and 180",
        0, 60)
    normal_tolerance_deg: float = opt(
        1.0, "extra error allowed on every region normal when verifying force closure", 0, 45)


@dataclass(frozen=True)
class HandModelConfig:
    """Which gripper the planner constrains grasps to (paper section 5)."""

    kind: str = opt("barrett", "hand model used to turn grasps into configurations",
                    choices=("barrett", "parallel_jaw"))
    forces_in_cones: bool = opt(
        True, "feasible also needs every finger's push inside its contact's friction cone")
    contact_margin_mm: float = opt(
        1.0, "reachability: material this close to a finger's touching position is its contact",
        0, 50)
    tolerance_directions: int = opt(
        16, "positioning tolerance: palm error directions sampled", 4, 360)
    tolerance_max_mm: float = opt(
        30.0, "positioning tolerance: largest palm error searched", 0.1, 1000)
    tolerance_resolution_mm: float = opt(
        0.01, "positioning tolerance: bisection stops at this precision", 1e-6, 10)


@dataclass(frozen=True)
class BarrettConfig:
    """The planar Barrett Hand model (DESIGN section 4)."""

    wrist_width_mm: float = opt(50.0, "distance between the F1 and F2 spread pivots", 1, 500)
    eta_mm: float = opt(101.0, "optimal finger extension (distal link square to a side)", 1, 500)
    extension_min_mm: float = opt(
        0.0, "shortest horizontal pivot-to-contact extension (a flexed finger reaches under its"
        " knuckle; 0 gives DESIGN's ~60 mm smallest tripod)", 0, 500)
    extension_max_mm: float = opt(155.0, "longest horizontal pivot-to-contact extension", 1, 500)
    spread_min_deg: float = opt(0.0, "lowest spread angle", 0, 180)
    spread_max_deg: float = opt(180.0, "highest spread angle", 0, 180)
    fingertip_radius_mm: float = opt(
        8.0, "fingertip seen from above as a disc of this radius (room, reachability)", 0.1, 100)
    preshape_clearance_mm: float = opt(
        15.0, "preshape: each finger opens this much beyond its contact extension", 0, 200)
    theta_step_deg: float = opt(
        2.0, "triplets: coarse wrist-orientation grid step before bracketing", 0.01, 30)

    def validate(self) -> None:
        if self.extension_min_mm >= self.extension_max_mm:
            raise ConfigError("config: barrett.extension_min_mm must be below extension_max_mm")
        if self.spread_min_deg > self.spread_max_deg:
            raise ConfigError("config: barrett.spread_min_deg must not exceed spread_max_deg")


@dataclass(frozen=True)
class ParallelJawConfig:
    """A parallel-jaw gripper, the second hand model."""

    opening_min_mm: float = opt(0.0, "smallest jaw opening", 0, 1000)
    opening_max_mm: float = opt(85.0, "largest jaw opening", 1, 1000)
    finger_width_mm: float = opt(20.0, "width of each jaw pad along the region", 0.1, 500)
    pad_thickness_mm: float = opt(
        10.0, "thickness of each jaw pad along the closing direction", 0.1, 200)
    preshape_clearance_mm: float = opt(
        10.0, "preshape: each jaw opens this much beyond its contact", 0, 200)

    def validate(self) -> None:
        if self.opening_min_mm >= self.opening_max_mm:
            raise ConfigError("config: parallel_jaw.opening_min_mm must be below opening_max_mm")


@dataclass(frozen=True)
class HandConfig:
    """The hand driver: which hand, over which transport."""

    model: str = opt("bh8-262", "hand protocol", choices=("bh8-262", "bh8-280"))
    fake: bool = opt(False, "drive an in-process protocol-faithful fake instead of a device")
    serial_port: str = opt("/dev/ttyS0", "BH8-262 serial device")
    baud: int = opt(9600, "BH8-262 serial rate (the hand's saved BAUD x 100)", 600, 115200)
    can_interface: str = opt("socketcan", "python-can interface for the BH8-280")
    can_channel: str = opt("can0", "python-can channel for the BH8-280")
    can_bitrate: int = opt(1000000, "CAN bit rate", 10000, 1000000)
    host_id: int = opt(0, "CAN node id the host sends as (libbarrett 0, BHand API 6)", 0, 31)
    exchange_timeout_s: float = opt(0.5, "deadline for one request/reply exchange", 0.001, 60)
    init_deadline_s: float = opt(20.0, "deadline for HI (initialisation)", 0.1, 300)
    # BH8-280 (CAN) driver
    can_wake_time_s: float = opt(
        1.0, "BH8-280: wait after SET STAT 2 before checking the pucks (libbarrett 1.0 s)", 0, 10)
    can_wake_window_s: float = opt(
        1.0, "BH8-280: after that wait, how long a puck may take to report STAT 2", 0.001, 10)
    can_wake_spacing_s: float = opt(
        0.01, "BH8-280: pause between SET STAT 2 to successive pucks (bus-off risk)", 0, 1)
    can_poll_interval_s: float = opt(
        0.025, "BH8-280: MODE polling period while waiting for a move (pyHand 25 ms)", 0.001, 1)
    can_max_temp_c: float = opt(
        65.0, "BH8-280: a puck hotter than this is a fault; the motors are stopped", 20, 150)
    can_position_tolerance_deg: float = opt(
        3.0, "BH8-280: a move ending farther than this from its target is a fault", 0.01, 45)
    # BH8-262 (serial) driver
    resync_quiet_s: float = opt(
        0.05, "BH8-262: after a prompt, silence this long ends a resync (stray bytes)", 0.001, 5)
    baud_switch_wait_s: float = opt(
        1.0, "BH8-262: wait after PSET BAUD before the host talks at the new rate", 0, 10)
    stop_timeout_s: float = opt(1.0, "deadline for the stop (T) exchange", 0.01, 30)
    # motion defaults (both models)
    preshape_deadline_s: float = opt(10.0, "deadline of a preshape move", 0.1, 300)
    close_deadline_s: float = opt(10.0, "deadline of close-until-contact", 0.1, 300)
    open_deadline_s: float = opt(10.0, "deadline of opening the fingers", 0.1, 300)
    close_velocity_deg_s: float = opt(
        40.0, "inner-joint closing velocity for close-until-contact", 1, 400)
    contact_strain_frac: float = opt(
        0.25, "contact threshold as a fraction of the gauge's full scale (262 255, 280 4095)",
        0.001, 1)
    tstop_ms: int = opt(50, "TSTOP: a stalled motor is stopped after this long", 0, 65535)
    # finger link model (reference section 3.3; kinematics.LinkModel)
    knuckle_mm: float = opt(50.0, "pivot to proximal joint (part of the extension)", 1, 200)
    proximal_mm: float = opt(70.0, "proximal (inner) link length", 1, 200)
    distal_mm: float = opt(50.0, "distal link length to the fingertip contact", 1, 200)
    distal_coupling: float = opt(0.3333333333, "outer angle per inner-joint angle", 0, 2)
    distal_offset_deg: float = opt(42.0, "outer-link angle offset (DH Phi3)", -90, 90)
    # the in-process fake hand (fake = true) and `graspd fake-hand`
    fake_speed: float = opt(1.0, "simulated time runs this many times faster than real", 0.01,
                            1000)
    fake_object: str = opt("", "sample object under the palm (box, bar, disc, nut; empty = none)")
    fake_faults: str = opt("", "fault plan spec (graspd.fake.faults), empty = none")
    fake_echo_cr: bool = opt(True, "BH8-262 fake: echo the CR that ends a command")
    fingertip_radius_mm: float = opt(8.0, "fake world: fingertip disc radius", 0.1, 50)

    def link_model(self) -> LinkModel:
        """The finger link model these values describe."""
        return LinkModel(self.knuckle_mm, self.proximal_mm, self.distal_mm,
                         self.distal_coupling, self.distal_offset_deg)

    def strain_full_scale(self) -> int:
        """Full scale of the strain gauges: 8-bit on the 262, 12-bit on the 280 (ref. 1.7, 2.5)."""
        return 255 if self.model == "bh8-262" else 4095

    def strain_threshold_counts(self) -> int:
        """``contact_strain_frac`` in raw SG counts of this hand model."""
        return max(1, round(self.contact_strain_frac * self.strain_full_scale()))


@dataclass(frozen=True)
class CameraConfig:
    """Where frames come from."""

    source: str = opt("scene", "camera (OpenCV), replay (image files) or scene (synthetic)",
                      choices=("camera", "replay", "scene"))
    device: str = opt("0", "camera: an OpenCV device index, a device path or a stream URL")
    width_px: int = opt(0, "camera: requested frame width (0 = the driver's default)", 0, 16384)
    height_px: int = opt(0, "camera: requested frame height (0 = the driver's default)", 0, 16384)
    auto_exposure: bool = opt(True, "camera: leave exposure to the driver")
    exposure: float = opt(0.0, "camera: CAP_PROP_EXPOSURE in the driver's units when not auto",
                          -1e6, 1e6)
    replay: str = opt("", "replay: a directory or a glob of image files, taken in name order")
    replay_loop: bool = opt(True, "replay: start again after the last image")
    rate_hz: float = opt(5.0, "frames per second delivered by the replay and scene sources",
                         0.1, 200)
    frame_timeout_s: float = opt(2.0, "a source silent this long is a camera fault", 0.05, 120)


@dataclass(frozen=True)
class SceneConfig:
    """The synthetic scene and fake world (demo and tests)."""

    sample: str = opt("nut", "bundled sample object placed on the table")
    width_px: int = opt(640, "rendered image width", 32, 8192)
    height_px: int = opt(480, "rendered image height", 32, 8192)
    place_mm: list[float] = opt(
        [], "table point [x, y] where the sample's centroid goes; empty = the middle of the view")
    rotate_deg: float = opt(0.0, "rotation of the sample about its centroid", -360, 360)
    noise_grey: float = opt(2.0, "sensor noise sigma in grey levels (0 = a clean render)", 0, 64)
    seed: int = opt(0, "noise generator seed (a given seed renders the same frames)", 0, 2**31)
    physics: bool = opt(True, "objects are rigid bodies on a table with friction "
                        "(docs/physics.md); false: fixed to the table, held by the direction rule")
    density_kg_m3: float = opt(600.0, "physics: object density", 1, 30000)
    height_mm: float = opt(40.0, "physics: object height (its weight; the view is from above)",
                           0.1, 1000)
    mu_finger: float = opt(0.5, "physics: fingertip-object friction coefficient", 0, 5)
    mu_table: float = opt(0.3, "physics: object-table friction coefficient", 0, 5)
    mu_objects: float = opt(0.4, "physics: object-object friction coefficient", 0, 5)
    finger_stiffness_n_per_mm: float = opt(
        5.0, "physics: fingertip force per mm it lags behind its motor (the link's elasticity)",
        0.01, 1000)
    finger_full_scale_n: float = opt(
        20.0, "physics: fingertip force at the strain gauge's full scale", 0.1, 1000)

    def physics_params(self) -> Any:
        """The :class:`~graspd.fake.physics.PhysicsParams` these values describe."""
        from graspd.fake.physics import PhysicsParams

        return PhysicsParams(density_kg_m3=self.density_kg_m3, height_mm=self.height_mm,
                             mu_finger=self.mu_finger, mu_table=self.mu_table,
                             mu_objects=self.mu_objects,
                             stiffness_n_per_mm=self.finger_stiffness_n_per_mm,
                             full_scale_n=self.finger_full_scale_n)


@dataclass(frozen=True)
class ArmConfig:
    """The arm that carries the hand."""

    kind: str = opt("fake", "fake (moves the hand in the fake world) or external (JSON lines)",
                    choices=("fake", "external"))
    speed_mm_s: float = opt(250.0, "fake arm: linear palm speed", 1, 5000)
    turn_speed_deg_s: float = opt(180.0, "fake arm: wrist rotation speed", 1, 5000)
    tick_s: float = opt(0.02, "fake arm: interval between palm pose updates", 0.001, 1)
    home_mm: list[float] = opt([0.0, 0.0, 250.0],
                               "palm pose [x, y, z] the arm starts at and retracts to")
    approach_height_mm: float = opt(
        150.0, "palm height above the table where the wrist is aligned, before descending",
        0, 2000)
    grasp_height_mm: float = opt(40.0, "palm height above the table while closing", 0, 2000)
    lift_mm: float = opt(60.0, "how far the grasped object is lifted", 0, 1000)
    external_address: str = opt(
        "unix:/run/graspd/arm.sock", "external arm: unix:PATH or tcp:HOST:PORT of the controller")
    external_timeout_s: float = opt(
        2.0, "external arm: allowance beyond a move's own deadline for the reply", 0.01, 120)


@dataclass(frozen=True)
class ExecutorConfig:
    """Grasp execution: deadlines and checks of each step."""

    step_deadline_s: float = opt(15.0, "deadline of each motion step", 0.1, 300)
    contact_tolerance_mm: float = opt(
        10.0, "a finger may stop this far from its planned extension (or the plan's tolerance "
        "when larger)", 0.1, 200)
    hold_strain_frac: float = opt(
        0.1, "grip check: each finger keeps at least this fraction of the gauge's full scale "
        "while holding and lifted (close velocity, contact strain, TSTOP: [hand])", 0, 1)
    slip_tolerance_deg: float = opt(
        3.0, "grip check: a finger that moves more than this after closing has slipped", 0.1, 90)
    settle_s: float = opt(0.2, "wait after the lift before checking the grip", 0, 10)
    stop_timeout_s: float = opt(2.0, "deadline for the stop sent on a fault, E-stop or exit",
                                0.05, 30)
    health_interval_s: float = opt(
        2.0, "between actions, ask the hand this often whether it is still there (0 = never)",
        0, 3600)


@dataclass(frozen=True)
class DaemonConfig:
    """The service: control socket and planning mode."""

    socket: str = opt("/run/graspd/graspd.sock", "control socket path (~ and $VARS expanded)")
    operator_group: str = opt(
        "graspd", "group whose members may move the hand and write properties (uid 0 and the "
        "daemon's own uid may too)")
    planning: str = opt("on_demand", "plan when asked, or on every new frame while idle",
                        choices=("on_demand", "continuous"))
    planner_worker: str = opt(
        "process", "plan in a worker process (the event loop never waits for the GIL) or a "
        "thread", choices=("process", "thread"))
    plan_interval_s: float = opt(1.0, "continuous planning: least time between two plans",
                                 0, 3600)
    plan_max_age_s: float = opt(120.0, "execute refuses a plan older than this (0 = no limit)",
                                0, 86400)
    require_hand_at_start: bool = opt(
        True, "exit with an error when the hand cannot be initialised at start (else FAULT)")
    max_clients: int = opt(128, "connections beyond this are refused", 1, 10000)
    max_line_bytes: int = opt(65536, "longest request line; longer ones close the connection",
                              256, 16777216)
    client_queue_max: int = opt(256, "outgoing messages queued per client before it is dropped",
                                4, 100000)
    client_write_timeout_s: float = opt(
        2.0, "a client that accepts no data for this long is disconnected", 0.01, 120)
    max_inflight: int = opt(8, "requests of one client being processed at once", 1, 1000)
    max_errors_per_client: int = opt(10, "a client sending this many bad requests is dropped",
                                     1, 100000)
    request_timeout_s: float = opt(60.0, "deadline of any one request (plan included)",
                                   0.1, 3600)
    log_level: str = opt("info", "least level logged",
                         choices=("debug", "info", "warning", "error"))


@dataclass(frozen=True)
class RankingConfig:
    """How usable configurations are ordered (``graspd learn --write`` fills the model)."""

    policy: str = opt("q", "rank by the paper's Q, by epsilon, by positioning tolerance, or by "
                      "the learned P(held)", choices=("q", "epsilon", "tolerance", "learned"))
    features: list[str] = opt([], "learned model: feature names (graspd.planner.learned)")
    weights: list[float] = opt([], "learned model: weight of each standardised feature")
    bias: float = opt(0.0, "learned model: intercept", -1e6, 1e6)
    mean: list[float] = opt([], "learned model: feature means used to standardise")
    scale: list[float] = opt([], "learned model: feature scales used to standardise")

    def model(self) -> Any:
        """The configured :class:`~graspd.planner.learned.LearnedModel`, or None."""
        if not self.features:
            return None
        from graspd.planner.learned import LearnedModel

        return LearnedModel(tuple(self.features), tuple(self.weights), self.bias,
                            tuple(self.mean), tuple(self.scale))

    def validate(self) -> None:
        model = self.model()
        if self.policy == "learned" and model is None:
            raise ConfigError('config: ranking.policy = "learned" needs a model (ranking.'
                              "features, weights, mean, scale: run graspd learn --write)")


@dataclass(frozen=True)
class HistoryConfig:
    """The execution log (docs/history.md)."""

    enabled: bool = opt(True, "record every execution in the log")
    path: str = opt("", "log database; empty = $STATE_DIRECTORY/history.sqlite3 under systemd, "
                    "else ~/.local/state/graspd/history.sqlite3")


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
    ranking: RankingConfig = field(default_factory=RankingConfig)
    history: HistoryConfig = field(default_factory=HistoryConfig)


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
