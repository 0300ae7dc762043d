"""Strict configuration loading: unknown keys, types and ranges fail with the key named."""

from pathlib import Path

import pytest

from graspd.config import MOVED_KEYS, Config, HandConfig, load_config, render_toml
from graspd.errors import ConfigError
from graspd.kinematics import HandModel

ROOT = Path(__file__).resolve().parents[1]


def test_bundled_config_is_the_rendered_defaults() -> None:
    assert (ROOT / "config" / "graspd.toml").read_text() == render_toml()
    assert load_config(ROOT / "config" / "graspd.toml") == Config()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[planner]\nbeta_dag = 10\n", "unknown key planner.beta_dag"),
        ("[plannr]\n", "unknown key plannr"),
        ("[planner]\nbeta_deg = 90\n", "planner.beta_deg = 90.0 is above its maximum 45"),
        ("[planner]\nbeta_deg = -1\n", "planner.beta_deg = -1.0 is below its minimum 0.1"),
        ("[planner]\nbeta_deg = 'ten'\n", "planner.beta_deg must be a number"),
        ("[planner]\nmax_regions = 3.5\n", "planner.max_regions must be an integer"),
        ("[vision]\npolarity = 'grey'\n", "vision.polarity = 'grey' is not one of"),
        ("[vision]\nsubpixel = 1\n", "vision.subpixel must be true or false"),
        ("planner = 3\n", "[planner] must be a table"),
        ("[planner\n", "is not valid TOML"),
    ],
)
def test_bad_config_is_one_line_error_naming_the_key(tmp_path: Path, text: str,
                                                     message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_overrides_beat_the_file_and_are_checked(tmp_path: Path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("[planner]\nbeta_deg = 10\nalpha_deg = 20\n")
    cfg = load_config(path, {"planner.beta_deg": 12.5, "calibration.mm_per_px": None})
    assert cfg.planner.beta_deg == 12.5
    assert cfg.planner.alpha_deg == 20.0
    assert cfg.calibration.mm_per_px == Config().calibration.mm_per_px
    with pytest.raises(ConfigError, match=r"planner\.beta_deg = 50\.0 is above"):
        load_config(path, {"planner.beta_deg": 50})


def test_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "nope.toml")


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("serial_port = '/dev/ttyUSB0'", "config: hand.serial_port moved to hand.serial.port"),
        ("can_channel = 'can1'", "config: hand.can_channel moved to hand.can.channel"),
        ("host_id = 6", "config: hand.host_id moved to hand.can.host_id"),
        ("distal_coupling = 0.4", "config: hand.distal_coupling moved to hand.links.coupling"),
        ("fake_speed = 2.0", "config: hand.fake_speed moved to hand.sim.speed"),
    ],
)
def test_an_old_flat_hand_key_is_one_line_naming_the_new_key(tmp_path: Path, line: str,
                                                             message: str) -> None:
    path = tmp_path / "old.toml"
    path.write_text(f"[hand]\nmodel = 'bh8-280'\n{line}\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value) == message
    with pytest.raises(ConfigError, match=r"^config: hand\.baud moved to hand\.serial\.baud$"):
        load_config(None, {"hand.baud": 115200})  # a command-line override is told the same


def test_every_moved_key_names_a_key_that_exists() -> None:
    for old, new in MOVED_KEYS.items():
        section, *tables, key = new.split(".")
        node: object = getattr(Config(), section)
        for t in tables:
            node = getattr(node, t)
        assert hasattr(node, key), f"{old} -> {new}"
        assert not hasattr(HandConfig(), old.removeprefix("hand.")), old


def test_the_nested_hand_tables_load(tmp_path: Path) -> None:
    path = tmp_path / "hand.toml"
    path.write_text("[hand]\nmodel = 'bh8-280'\n[hand.can]\nchannel = 'can1'\n"
                    "[hand.links]\ncoupling = 0.5\n[hand.sim]\nspeed = 3.0\n"
                    "[hand.serial]\nbaud = 38400\n")
    hand = load_config(path).hand
    assert hand.model is HandModel.BH8_280 and hand.strain_full_scale() == 4095
    assert hand.can.channel == "can1" and hand.can.interface == "socketcan"
    assert hand.link_model().coupling == 0.5 and hand.sim.speed == 3.0
    assert hand.serial.baud == 38400
    with pytest.raises(ConfigError, match=r"unknown key hand\.can\.chanel"):
        load_config(None, {"hand.can.chanel": "can1"})
