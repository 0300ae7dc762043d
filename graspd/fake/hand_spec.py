"""Per-model tables of the simulated hand: units, stops, power-up property values, ranges.

What differs between the BH8-262 and the BH8-280 as far as the fake's model is concerned; the
firmware-facing store (:mod:`graspd.fake.hand_sim`) and the motor physics
(:mod:`graspd.fake.motion`) read these and never test the model name.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from graspd.kinematics import CountScale, HandModel

MOTORS = (1, 2, 3, 4)
FINGER_MOTORS = (1, 2, 3)
SPREAD = 4


@dataclass(frozen=True)
class ModelSpec:
    """What differs between the BH8-262 and the BH8-280 as far as the model is concerned."""

    model: HandModel
    scale: CountScale
    vel_counts_s_per_unit: float  # MCV/MOV/MV/V unit in counts/s
    accel_counts_s2_per_unit: float  # ACCEL unit in counts/s^2
    sg_full_scale: int
    spread_sg: int  # what the spread (no gauge) reads as SG
    finger_max_deg: float  # hard stop of the inner joint
    spread_max_deg: float
    tstop_zero_never: bool  # TSTOP = 0 means "never stop on stall"
    temp_units_per_c: float  # TEMP/PTEMP raw units per degree C
    finger_defaults: Mapping[str, int]
    spread_defaults: Mapping[str, int]
    global_defaults: Mapping[str, int]
    read_only: frozenset[str]
    ranges: Mapping[str, tuple[int, int]]
    hsg_zero_disables: bool  # HSG = 0 switches the high-strain stop off (as >= full scale does)
    not_live: frozenset[str]  # live properties this model does not have
    puck_identity: bool  # each motor has its own SN, ID, PIDX, JIDX (a puck per motor)
    speed_property: str | None  # one top speed for every move (280 MV), else MCV/MOV
    overtemp_property: str | None  # the limit is this property (280 OTEMP), else SimParams'

    def hsg_enabled(self, hsg: int) -> bool:
        if hsg == 0 and self.hsg_zero_disables:
            return False
        return hsg < self.sg_full_scale


_LOOP_PROPS = {"LCV": 1, "LCVC": 1, "LCPG": 1, "LCT": 0, "LFV": 1, "LFVC": 1, "LFS": 1,
               "LFAP": 1, "LFDP": 0, "LFDPC": 1, "LFBP": 0, "LFAIN": 0}

# BH8-262: velocities in counts per 10 ms, ACCEL in counts per 10 ms per ms (fake's choice;
# the reference gives only the ranges), SG 0..255, TEMP in tenths of a degree C.
BH262 = ModelSpec(
    model=HandModel.BH8_262,
    scale=CountScale.for_model(HandModel.BH8_262),
    vel_counts_s_per_unit=100.0,
    accel_counts_s2_per_unit=100_000.0,
    sg_full_scale=HandModel.BH8_262.facts.strain_full_scale,
    spread_sg=255,
    finger_max_deg=142.4,
    spread_max_deg=180.0,
    tstop_zero_never=False,
    temp_units_per_c=10.0,
    finger_defaults={"MCV": 100, "MOV": 100, "ACCEL": 4, "HSG": 256, "LSG": 0, "TSTOP": 50,
                     "HOLD": 0, "MPE": 20, "DP": 0, "DS": 2500, "OT": 0, "CT": 17800,
                     "SN": 0, **_LOOP_PROPS},
    spread_defaults={"MCV": 60, "MOV": 60, "ACCEL": 4, "HSG": 256, "LSG": 0, "TSTOP": 50,
                     "HOLD": 1, "MPE": 5, "DP": 0, "DS": 350, "OT": 0, "CT": 3150,
                     "SN": 0, **_LOOP_PROPS},
    global_defaults={"BAUD": 96, "LFT": 0, "LFDPD": 0, "SN": 26201},
    read_only=frozenset({"P", "S", "SG", "BD", "BP", "BS", "TEMP", "PTEMP", "UPSECS", "OD",
                         "SN"}),
    ranges={"MCV": (16, 4080), "MOV": (16, 4080), "HSG": (0, 256), "LSG": (0, 256),
            "HOLD": (0, 1), "TSTOP": (0, 65535), "MPE": (0, 30000), "DP": (0, 30000),
            "DS": (0, 30000), "OT": (0, 30000), "CT": (0, 30000), "ACCEL": (1, 255),
            "BAUD": (6, 1152), "LCV": (0, 1), "LCPG": (0, 1), "LCT": (0, 1), "LFV": (0, 1),
            "LFS": (0, 1), "LFAP": (0, 1), "LFDP": (0, 1), "LFBP": (0, 1), "LFAIN": (0, 1),
            "LFT": (0, 1), "LFDPD": (0, 1), "LCVC": (1, 255), "LFVC": (1, 255),
            "LFDPC": (1, 255)},
    hsg_zero_disables=False,
    not_live=frozenset({"JP"}),
    puck_identity=False,
    speed_property=None,
    overtemp_property=None,
)

_280_COMMON = {"VERS": 175, "ERROR": 0, "STAT": 0, "OTEMP": 60, "T": 0, "MT": 2200,
               "MCV": 200, "MOV": 200, "E": 0, "OT": 0, "DS": 25600, "CTS": 4096, "IVEL": -75,
               "IOFF": 0, "MPE": 250, "KI": 0, "ACCEL": 200, "IPNM": 20000, "HALLH": 7,
               "POLES": 6, "IKP": 500, "IKI": 204, "IKCOR": 102, "TIE": 0, "GRPA": 0, "GRPB": 7,
               "GRPC": 5, "HSG": 0, "LSG": 0, "TACT": 0, "TACTID": 0, "LCVC": 1, "LCTC": 0,
               "LFLAGS": 0, "MDS": 0, "MOFST": 0, "IOFST": 0, "THERM": 0}

# BH8-280: velocities in counts/ms, ACCEL Q8.8 counts/ms^2, SG 0..4095, TEMP in degrees C,
# pyHand's set_puck_like values as power-up defaults (reference section 2.8).
BH280 = ModelSpec(
    model=HandModel.BH8_280,
    scale=CountScale.for_model(HandModel.BH8_280),
    vel_counts_s_per_unit=1000.0,
    accel_counts_s2_per_unit=1_000_000.0 / 256.0,
    sg_full_scale=HandModel.BH8_280.facts.strain_full_scale,
    spread_sg=0,
    finger_max_deg=140.0,
    spread_max_deg=180.6,
    tstop_zero_never=True,
    temp_units_per_c=1.0,
    finger_defaults={**_280_COMMON, "ROLE": 5 | 0x0800, "CT": 195000, "DP": 45000, "MV": 200,
                     "HOLD": 0, "TSTOP": 50, "KP": 500, "KD": 2500},
    spread_defaults={**_280_COMMON, "ROLE": 5, "CT": 35950, "DP": 17975, "MV": 50, "HOLD": 1,
                     "TSTOP": 150, "KP": 1000, "KD": 10000},
    global_defaults={},
    read_only=frozenset({"SG", "TEMP", "PTEMP", "UPSECS", "OD", "JP", "THERM"}),
    ranges={"HOLD": (0, 1), "TSTOP": (0, 65535), "MODE": (0, 5)},
    hsg_zero_disables=True,
    not_live=frozenset({"BS", "S"}),
    puck_identity=True,
    speed_property="MV",
    overtemp_property="OTEMP",
)

SPECS = {HandModel.BH8_262: BH262, HandModel.BH8_280: BH280}
