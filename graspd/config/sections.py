"""The configuration's sections: one frozen dataclass per ``[section]`` of the TOML file.

Every tunable number lives here, with its unit in its name, its one-line doc and its range in
:func:`~graspd.config.schema.opt`; a kind with a fixed set of values is a ``Literal`` (the
loader rejects any other). ``config/graspd.toml`` is rendered from these classes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from graspd.config.schema import opt
from graspd.errors import ConfigError
from graspd.kinematics import HandModel, LinkModel


@dataclass(frozen=True)
class VisionConfig:
    """Segmentation and contour extraction."""

    polarity: Literal["auto", "dark", "light"] = opt(
        "auto", "object vs background: auto (border decides), dark or light objects")
    threshold: Literal["otsu", "adaptive", "fixed"] = opt(
        "otsu", "global Otsu, adaptive (Otsu after flattening uneven light) or fixed")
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
    max_input_mpx: float = opt(
        25.0, "images of more megapixels are refused before decoding (decompression bombs)",
        0.01, 1000)
    segmentation: Literal["background", "grey"] = opt(
        "background", "background (CIELAB distance from a model of the table: lighter, darker "
        "and coloured objects at once) or grey (one grey threshold, polarity from the border)")
    background_model: str = opt(
        "", "empty-table model file (graspd calibrate --background); empty = estimate the "
        "table from each frame")
    background_degree: int = opt(
        2, "frame estimate: polynomial degree of the table's illumination gradient", 0, 4)
    min_delta_e: float = opt(
        6.0, "least CIELAB distance (delta E 1976) from the table that can be an object", 0.5, 100)
    noise_factor: float = opt(
        6.0, "an object differs from the table by this many times the frame's median delta E "
        "(or the empty-table model's per-pixel spread)", 1, 100)
    workspace: Literal["auto", "off"] = opt(
        "auto", "auto (the largest table-coloured region that objects lie on; a configured "
        "polygon overrides) or off (the whole frame)")
    workspace_px: list[list[float]] = opt(
        [], "workspace polygon [[x, y], ...] in image pixels (graspd calibrate --workspace)")
    workspace_mm: list[list[float]] = opt(
        [], "workspace polygon [[x, y], ...] in table millimetres (used when workspace_px is "
        "empty)")
    shadow_min_ratio: float = opt(
        0.2, "a region as dark as this fraction of the table's light (or darker) is never a "
        "shadow", 0, 1)
    shadow_chroma_tol: float = opt(
        0.04, "shadow: chromaticity (a*, b* over L* + 16) within this of the table's", 0, 1)
    shadow_sharp_frac: float = opt(
        0.5, "a darker same-chromaticity region is an object when at least this fraction of "
        "its edge to the table is sharp (a soft shadow's is not)", 0, 1)
    neck_ratio: float = opt(
        0.4, "touching objects: a neck narrower than this fraction of the thinner part's "
        "width is cut where the image shows the contact", 0, 1)

    def validate(self) -> None:
        for key in ("workspace_px", "workspace_mm"):
            poly = getattr(self, key)
            if poly and (len(poly) < 3 or any(len(p) != 2 for p in poly)):
                raise ConfigError(f"config: vision.{key} must be 3 or more [x, y] points")


@dataclass(frozen=True)
class CalibrationConfig:
    """Pixels to table millimetres, and the lens."""

    mm_per_px: float = opt(0.5, "uniform scale, millimetres per pixel", 1e-4, 1e3)
    origin_px: list[float] = opt([0.0, 0.0], "pixel that is the table origin", lengths=(2,))
    homography: list[list[float]] = opt(
        [], "3x3 image-to-table homography (mm); empty = use mm_per_px and origin_px",
        lengths=(0, 3))
    camera_matrix: list[list[float]] = opt(
        [], "lens: 3x3 intrinsics [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (graspd calibrate with "
        "several views); empty = no undistortion, the homography is for raw frames",
        lengths=(0, 3))
    dist_coeffs: list[float] = opt([], "lens: OpenCV distortion coefficients k1 k2 p1 p2 [k3]",
                                   lengths=(0, 4, 5, 8, 12, 14))
    lens_size_px: list[int] = opt(
        [], "lens: [width, height] of the frames the lens model was fitted on", lengths=(0, 2))

    def validate(self) -> None:
        if any(len(row) != 3 for row in self.homography):
            raise ConfigError("config: calibration.homography must be 3 rows of 3 numbers, not "
                              f"rows of {', '.join(str(len(r)) for r in self.homography)}")
        if self.camera_matrix:
            if any(len(r) != 3 for r in self.camera_matrix):
                raise ConfigError("config: calibration.camera_matrix must be 3x3")
            if not self.dist_coeffs or len(self.lens_size_px) != 2:
                raise ConfigError("config: calibration.camera_matrix needs dist_coeffs (4, 5, 8, "
                                  "12 or 14 values) and lens_size_px [width, height]")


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
    contacts: Literal["focus", "refined"] = opt(
        "refined", "pair and triplet contacts: focus (the paper's: feasible-region centres, the"
        " focus projected) or refined (moved within the regions to the largest epsilon that"
        " stays robustly force closure; docs/contacts.md)")
    refine_margin_mm: float = opt(
        2.0, "refined contacts stay this far inside their region's ends", 0, 100)
    kernels: Literal["auto", "numpy", "numba"] = opt(
        "auto", "the planner's hot loops compiled (numba, pip install 'graspd[fast]'; the same"
        " plans; docs/kernels.md): numba, numpy, or auto: numba in long-lived processes that"
        " load it at start (the daemon's planner worker, graspd bench), numpy elsewhere")


@dataclass(frozen=True)
class HandModelConfig:
    """Which gripper the planner constrains grasps to (paper section 5)."""

    kind: Literal["barrett", "parallel_jaw"] = opt(
        "barrett", "hand model used to turn grasps into configurations")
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
class HandSerialConfig:
    """``[hand.serial]``: the BH8-262 on RS-232."""

    port: str = opt("/dev/ttyS0", "BH8-262 serial device")
    baud: int = opt(9600, "BH8-262 serial rate (the hand's saved BAUD x 100)", 600, 115200)
    resync_quiet_s: float = opt(
        0.05, "BH8-262: after a prompt, silence this long ends a resync (stray bytes)", 0.001, 5)
    baud_switch_wait_s: float = opt(
        1.0, "BH8-262: wait after PSET BAUD before the host talks at the new rate", 0, 10)


@dataclass(frozen=True)
class HandCanConfig:
    """``[hand.can]``: the BH8-280 on CAN."""

    interface: str = opt("socketcan", "python-can interface for the BH8-280")
    channel: str = opt("can0", "python-can channel for the BH8-280")
    bitrate: int = opt(1000000, "CAN bit rate", 10000, 1000000)
    host_id: int = opt(0, "CAN node id the host sends as (libbarrett 0, BHand API 6)", 0, 31)
    wake_time_s: float = opt(
        1.0, "BH8-280: wait after SET STAT 2 before checking the pucks (libbarrett 1.0 s)", 0, 10)
    wake_window_s: float = opt(
        1.0, "BH8-280: after that wait, how long a puck may take to report STAT 2", 0.001, 10)
    wake_spacing_s: float = opt(
        0.01, "BH8-280: pause between SET STAT 2 to successive pucks (bus-off risk)", 0, 1)
    poll_interval_s: float = opt(
        0.025, "BH8-280: MODE polling period while waiting for a move (pyHand 25 ms)", 0.001, 1)
    max_temp_c: float = opt(
        65.0, "BH8-280: a puck hotter than this is a fault; the motors are stopped", 20, 150)
    position_tolerance_deg: float = opt(
        3.0, "BH8-280: a move ending farther than this from its target is a fault", 0.01, 45)


@dataclass(frozen=True)
class HandLinksConfig:
    """``[hand.links]``: the finger link model (reference section 3.3; kinematics.LinkModel)."""

    knuckle_mm: float = opt(50.0, "pivot to proximal joint (part of the extension)", 1, 200)
    proximal_mm: float = opt(70.0, "proximal (inner) link length", 1, 200)
    distal_mm: float = opt(50.0, "distal link length to the fingertip contact", 1, 200)
    coupling: float = opt(0.3333333333, "outer angle per inner-joint angle", 0, 2)
    offset_deg: float = opt(42.0, "outer-link angle offset (DH Phi3)", -90, 90)

    def link_model(self) -> LinkModel:
        """The finger link model these values describe."""
        return LinkModel(self.knuckle_mm, self.proximal_mm, self.distal_mm, self.coupling,
                         self.offset_deg)


@dataclass(frozen=True)
class HandSimConfig:
    """``[hand.sim]``: the in-process fake hand (``hand.fake = true``) and its world."""

    speed: float = opt(1.0, "simulated time runs this many times faster than real", 0.01, 1000)
    object: str = opt("", "sample object under the palm (box, bar, disc, nut; empty = none)")
    faults: str = opt("", "fault plan spec (graspd.fake.faults), empty = none")
    echo_cr: bool = opt(True, "BH8-262 fake: echo the CR that ends a command")
    fingertip_radius_mm: float = opt(8.0, "fake world: fingertip disc radius", 0.1, 50)


@dataclass(frozen=True)
class HandConfig:
    """The hand driver: which hand, its deadlines and motion defaults; transports in tables."""

    model: HandModel = opt(HandModel.BH8_262, "hand protocol")
    fake: bool = opt(False, "drive an in-process protocol-faithful fake instead of a device")
    exchange_timeout_s: float = opt(0.5, "deadline for one request/reply exchange", 0.001, 60)
    init_deadline_s: float = opt(20.0, "deadline for HI (initialisation)", 0.1, 300)
    stop_timeout_s: float = opt(1.0, "deadline for the stop (T) exchange", 0.01, 30)
    max_temp_c: float = opt(
        65.0, "a hand at or above this (TEMP, degrees C) is a fault: checked after every step "
        "and by the health check (both models; [hand.can] max_temp_c is the 280 driver's own)",
        20, 150)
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
    serial: HandSerialConfig = field(default_factory=HandSerialConfig)
    can: HandCanConfig = field(default_factory=HandCanConfig)
    links: HandLinksConfig = field(default_factory=HandLinksConfig)
    sim: HandSimConfig = field(default_factory=HandSimConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "model", HandModel(self.model))  # TOML gives the value

    def link_model(self) -> LinkModel:
        """The finger link model ``[hand.links]`` describes."""
        return self.links.link_model()

    def strain_full_scale(self) -> int:
        """Full scale of the strain gauges: 8-bit on the 262, 12-bit on the 280 (ref. 1.7, 2.5)."""
        return self.model.facts.strain_full_scale

    def strain_threshold_counts(self) -> int:
        """``contact_strain_frac`` in raw SG counts of this hand model."""
        return max(1, round(self.contact_strain_frac * self.strain_full_scale()))


# Keys that moved when [hand] became nested tables: a file or flag using one gets a one-line
# error naming the new key, never a silent default.
MOVED_KEYS = {
    **{f"hand.{old}": f"hand.serial.{new}" for old, new in (
        ("serial_port", "port"), ("baud", "baud"), ("resync_quiet_s", "resync_quiet_s"),
        ("baud_switch_wait_s", "baud_switch_wait_s"))},
    **{f"hand.{old}": f"hand.can.{new}" for old, new in (
        ("can_interface", "interface"), ("can_channel", "channel"), ("can_bitrate", "bitrate"),
        ("host_id", "host_id"), ("can_wake_time_s", "wake_time_s"),
        ("can_wake_window_s", "wake_window_s"), ("can_wake_spacing_s", "wake_spacing_s"),
        ("can_poll_interval_s", "poll_interval_s"), ("can_max_temp_c", "max_temp_c"),
        ("can_position_tolerance_deg", "position_tolerance_deg"))},
    **{f"hand.{old}": f"hand.links.{new}" for old, new in (
        ("knuckle_mm", "knuckle_mm"), ("proximal_mm", "proximal_mm"), ("distal_mm", "distal_mm"),
        ("distal_coupling", "coupling"), ("distal_offset_deg", "offset_deg"))},
    **{f"hand.{old}": f"hand.sim.{new}" for old, new in (
        ("fake_speed", "speed"), ("fake_object", "object"), ("fake_faults", "faults"),
        ("fake_echo_cr", "echo_cr"), ("fingertip_radius_mm", "fingertip_radius_mm"))},
}


@dataclass(frozen=True)
class CameraConfig:
    """Where frames come from."""

    source: Literal["camera", "replay", "scene"] = opt(
        "scene", "camera (OpenCV), replay (image files) or scene (synthetic)")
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
        [], "table point [x, y] where the sample's centroid goes; empty = the middle of the view",
        lengths=(0, 2))
    rotate_deg: float = opt(0.0, "rotation of the sample about its centroid", -360, 360)
    noise_grey: float = opt(2.0, "sensor noise sigma in grey levels (0 = a clean render)", 0, 64)
    seed: int = opt(0, "noise generator seed (a given seed renders the same frames)", 0, 2**31)
    calibration_error_mm: list[float] = opt(
        [], "the camera's true image-to-table map differs from [calibration] by this shift "
        "[x, y] (the plan's table coordinates are off by it)")
    calibration_error_deg: float = opt(
        0.0, "... and by this rotation about the view's centre", -180, 180)
    calibration_error_sigma_mm: float = opt(
        0.0, "random part of the shift: standard deviation, drawn once with seed", 0, 100)
    calibration_error_sigma_deg: float = opt(
        0.0, "random part of the rotation: standard deviation, drawn once with seed", 0, 45)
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


@dataclass(frozen=True)
class ArmConfig:
    """The arm that carries the hand."""

    kind: Literal["fake", "external"] = opt(
        "fake", "fake (moves the hand in the fake world) or external (JSON lines)")
    speed_mm_s: float = opt(250.0, "fake arm: linear palm speed", 1, 5000)
    turn_speed_deg_s: float = opt(180.0, "fake arm: wrist rotation speed", 1, 5000)
    tick_s: float = opt(0.02, "fake arm: interval between palm pose updates", 0.001, 1)
    home_mm: list[float] = opt([0.0, 0.0, 250.0],
                               "palm pose [x, y, z] the arm starts at and retracts to",
                               lengths=(3,))
    approach_height_mm: float = opt(
        150.0, "palm height above the table where the wrist is aligned, before descending",
        0, 2000)
    grasp_height_mm: float = opt(40.0, "palm height above the table while closing", 0, 2000)
    lift_mm: float = opt(60.0, "how far the grasped object is lifted", 0, 1000)
    external_address: str = opt(
        "unix:/run/graspd/arm.sock", "external arm: unix:PATH or tcp:HOST:PORT of the controller")
    external_timeout_s: float = opt(
        2.0, "external arm: allowance beyond a move's own deadline for the reply", 0.01, 120)
    error_mm: list[float] = opt(
        [], "fake arm: fixed palm position error [x, y] (where it goes minus where it is sent)")
    error_deg: float = opt(0.0, "fake arm: fixed wrist angle error", -180, 180)
    error_sigma_mm: float = opt(
        0.0, "fake arm: standard deviation of a random x and y error, drawn once per run", 0, 100)
    error_sigma_deg: float = opt(
        0.0, "fake arm: standard deviation of a random wrist angle error, drawn once", 0, 45)
    error_seed: int = opt(0, "fake arm: seed of the random error", 0, 2**31)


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
        "graspd-operator", "group whose members may move the hand and write properties (uid 0 "
        "and the daemon's own uid may too); the socket's own group may only connect and read")
    planning: Literal["on_demand", "continuous"] = opt(
        "on_demand", "plan when asked, or on every new frame while idle")
    planner_worker: Literal["process", "thread"] = opt(
        "process", "plan in a worker process (the event loop never waits for the GIL) or a "
        "thread")
    plan_interval_s: float = opt(1.0, "continuous planning: least time between two plans",
                                 0, 3600)
    plan_max_age_s: float = opt(120.0, "execute refuses a plan older than this (0 = no limit)",
                                0, 86400)
    require_hand_at_start: bool = opt(
        True, "exit with an error when the hand cannot be initialised at start (else FAULT)")
    max_clients: int = opt(128, "connections beyond this go to the estop reserve", 1, 10000)
    estop_reserve: int = opt(
        8, "connections beyond max_clients that may send one estop or stop", 1, 1000)
    first_request_timeout_s: float = opt(
        10.0, "a connection that sends no request for this long after connecting is closed",
        0.1, 3600)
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
    log_level: Literal["debug", "info", "warning", "error"] = opt("info", "least level logged")
    hand_rate_hz: float = opt(20.0, "hand topic: readings per second while anyone subscribes "
                                    "(fewer when the link is slower)", 0.1, 50)

    def validate(self) -> None:
        if "\0" in self.socket:
            raise ConfigError("config: daemon.socket must not contain a NUL character")


@dataclass(frozen=True)
class ViewConfig:
    """``graspd view``: the live page (a client of the control socket)."""

    host: str = opt("127.0.0.1", "address the page is served on")
    allow_remote: bool = opt(False, "allow a host other than loopback (then use a proxy with TLS)")
    port: int = opt(8470, "TCP port of the page", 1, 65535)
    token_file: str = opt("~/.graspd/view.token",
                          "where the view writes the operator token for motion (mode 0640)")


@dataclass(frozen=True)
class MetricsConfig:
    """``graspd metrics``: the Prometheus exporter (a client of the control socket)."""

    host: str = opt("127.0.0.1", "address /metrics is served on")
    allow_remote: bool = opt(False, "allow a host other than loopback")
    port: int = opt(9847, "TCP port of /metrics", 1, 65535)
    textfile: str = opt("", "also write the metrics to this .prom file (node exporter)")
    interval_s: float = opt(15.0, "seconds between two textfile writes", 0.1, 3600)


# The JointState names of Robotnik's bhand_node (bhand_controller/config/bhand.yaml; the URDF
# joints of its bhand_description), in the order F1, F1_TIP, F2, F2_TIP, F3, F3_TIP, SPREAD_1,
# SPREAD_2: github.com/RobotnikAutomation/barrett_hand.
BHAND_JOINT_NAMES = ["bh_j12_joint", "bh_j13_joint", "bh_j22_joint", "bh_j23_joint",
                     "bh_j32_joint", "bh_j33_joint", "bh_j11_joint", "bh_j21_joint"]


@dataclass(frozen=True)
class RosConfig:
    """``graspd ros-bridge``: the daemon as a ROS 2 node, a client of the control socket."""

    node_name: str = opt("graspd", "ROS node name of the bridge")
    namespace: str = opt("bhand", "namespace of its topics and services (Barrett's wrappers "
                                  "use bhand); diagnostics go to /diagnostics")
    joint_names: list[str] = opt(
        BHAND_JOINT_NAMES, "joint_states names for F1, F1_TIP, F2, F2_TIP, F3, F3_TIP, "
        "SPREAD_1, SPREAD_2 (Robotnik's bhand URDF names)")
    effort_poly: list[float] = opt(
        [1.0, 0.0], "joint_states effort from strain: polynomial in the strain as a fraction "
        "of the gauge's full scale, highest power first; [1, 0] publishes that fraction "
        "(uncalibrated); Robotnik's BH8-280 fit in N m is [18.911, -28.641, 15.414, -2.85]")
    plan_frame: str = opt("graspd_table", "frame_id of the plan markers: the table plane, "
                                          "x/y as the calibration's table axes, metres")
    image_rate_hz: float = opt(
        2.0, "most annotated frames published per second, only while someone subscribes "
        "(0 = none)", 0, 30)
    status_interval_s: float = opt(1.0, "status poll and diagnostics period", 0.05, 60)
    reconnect_interval_s: float = opt(1.0, "wait between attempts to reach the daemon",
                                      0.05, 60)
    rank_services: int = opt(10, "execute_rank_1 .. execute_rank_N services (0 = none)",
                             0, 100)
    call_timeout_s: float = opt(30.0, "deadline of one daemon request made for a service",
                                0.1, 600)

    def validate(self) -> None:
        if len(self.joint_names) != len(BHAND_JOINT_NAMES):
            raise ConfigError(f"config: ros.joint_names needs {len(BHAND_JOINT_NAMES)} names "
                              f"(F1, F1_TIP, F2, F2_TIP, F3, F3_TIP, SPREAD_1, SPREAD_2), "
                              f"not {len(self.joint_names)}")
        if not self.effort_poly:
            raise ConfigError("config: ros.effort_poly needs at least one coefficient")


@dataclass(frozen=True)
class RankingConfig:
    """How usable configurations are ordered (``graspd learn --write`` fills the model)."""

    policy: Literal["q", "epsilon", "tolerance", "learned"] = opt(
        "q", "rank by the paper's Q, by epsilon, by positioning tolerance, or by the learned "
        "P(held)")
    features: list[str] = opt([], "learned model: feature names (graspd.planner.learned)")
    weights: list[float] = opt([], "learned model: weight of each standardised feature")
    bias: float = opt(0.0, "learned model: intercept", -1e6, 1e6)
    mean: list[float] = opt([], "learned model: feature means used to standardise")
    scale: list[float] = opt([], "learned model: feature scales used to standardise")

    def validate(self) -> None:
        if self.policy == "learned" and not self.features:
            raise ConfigError('config: ranking.policy = "learned" needs a model (ranking.'
                              "features, weights, mean, scale: run graspd learn --write)")
        n = len(self.features)
        if (len(self.weights), len(self.mean), len(self.scale)) != (n, n, n):
            raise ConfigError("config: ranking.features, weights, mean and scale must be lists "
                              "of one length")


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
    view: ViewConfig = field(default_factory=ViewConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    ros: RosConfig = field(default_factory=RosConfig)
    ranking: RankingConfig = field(default_factory=RankingConfig)
    history: HistoryConfig = field(default_factory=HistoryConfig)
