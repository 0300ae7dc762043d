"""Strict configuration loading: unknown keys, types and ranges fail with the key named."""

from pathlib import Path

import pytest

from graspd.config import Config, load_config, render_toml
from graspd.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_bundled_config_is_the_rendered_defaults() -> None:
    assert (ROOT / "config" / "graspd.toml").read_text() == render_toml()
    assert load_config(ROOT / "config" / "graspd.toml") == Config()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[planner]\nbeta_dag = 10\n",
         "unknown key planner.beta_dag (did you mean 'beta_deg'?)"),
        ("[plannr]\n", "unknown key plannr (did you mean 'planner'?)"),
        ("[planner]\nzzz = 1\n", "unknown key planner.zzz"),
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
