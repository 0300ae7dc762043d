"""``graspd plan`` end to end: samples, summary, JSON, annotated output and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from graspd.calibration import Calibration
from graspd.cli.main import main
from graspd.samples import SAMPLES, load_sample
from graspd.vision.render import render_polygons


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(["plan", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(code: int, err: str, *fragments: str) -> None:
    assert code != 0
    assert err.startswith("graspd: error: ") and err.count("\n") == 1, err
    for f in fragments:
        assert f in err


def test_without_an_image_it_lists_the_samples(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys)
    assert code == 0
    for name, s in SAMPLES.items():
        assert any(line.split()[:2] == [name, f"{s.mm_per_px:g}"] for line in out.splitlines())


def test_sample_nut_summary(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--sample", "nut")
    assert code == 0
    assert "0.3 mm/px" in out and "object 0:" in out and "1 hole(s)" in out
    assert "expand" in out and "triplets" in out and "rejections:" in out
    assert "timings (ms): vision" in out


def test_sample_nut_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--sample", "nut", "--json")
    assert code == 0
    plan = json.loads(out)
    assert plan["version"] == 1
    configs = plan["configurations"]
    assert configs, "the nut (70 mm across flats) fits the Barrett Hand"
    assert [c["rank"] for c in configs] == list(range(1, len(configs) + 1))
    assert all(c["feasible"] and c["reachable"] for c in configs)
    qs = [c["quality"]["Q"] for c in configs]
    assert qs == sorted(qs)
    for c in configs:  # Q is the normalised sum of its criteria (DESIGN section 4)
        q = c["quality"]
        beta = np.radians(plan["params"]["beta_deg"])
        semi = plan["objects"][c["object"]]["semi_axes_mm"]
        eta = plan["params"]["hand"]["eta_mm"]
        expect = q["FL"] / (3 * (beta / 2) ** 2) + q["FE"] / eta ** 2 + q["CD"] / np.mean(semi)
        assert q["Q"] == pytest.approx(expect, rel=1e-3, abs=1e-5)
    assert plan["image"]["mm_per_px"] == 0.3 and plan["image"]["width"] == 640
    assert set(plan["timings_ms"]) == {"vision", "regions", "pairs", "triplets", "hand",
                                       "total"}
    regions = {r["id"]: r for o in plan["objects"] for r in o["regions"]}
    assert len(regions) == sum(len(o["regions"]) for o in plan["objects"])
    hole = {i for i, r in regions.items() if r["contour"] == 1}
    expand = [p for p in plan["pairs"] if p["kind"] == "expand"]
    assert expand and all(set(p["regions"]) <= hole for p in expand)
    assert all(p["epsilon"] > 0 for p in plan["pairs"] + plan["triplets"])
    for r in regions.values():
        assert np.hypot(*r["normal"]) == pytest.approx(1.0, abs=1e-5)


def test_top_and_all_shape_the_configuration_list(capsys: pytest.CaptureFixture[str]) -> None:
    ranked = json.loads(run(capsys, "--sample", "nut", "--json")[1])["configurations"]
    top = json.loads(run(capsys, "--sample", "nut", "--json", "--top", "2")[1])["configurations"]
    assert top == ranked[:2]
    every = json.loads(run(capsys, "--sample", "nut", "--json", "--all")[1])["configurations"]
    assert every[:len(ranked)] == ranked
    discarded = every[len(ranked):]
    assert discarded and all(c["rank"] == 0 and c["reason"] for c in discarded)
    assert all(not (c["feasible"] and c["reachable"]) for c in discarded)
    one_line_error(*run(capsys, "--sample", "nut", "--top", "-1")[::2], "--top")


def test_flags_override_scale_and_beta(capsys: pytest.CaptureFixture[str]) -> None:
    base = json.loads(run(capsys, "--sample", "hexagon", "--json")[1])
    coarse = json.loads(run(capsys, "--sample", "hexagon", "--json", "--mm-per-px", "0.6",
                            "--beta-deg", "5")[1])
    assert coarse["image"]["mm_per_px"] == 0.6 and coarse["params"]["beta_deg"] == 5.0
    ratio = coarse["objects"][0]["area_mm2"] / base["objects"][0]["area_mm2"]
    assert ratio == pytest.approx(4.0, rel=0.01)


def test_flag_beats_the_config_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    cfg = tmp_path / "g.toml"
    cfg.write_text("[planner]\nbeta_deg = 20.0\n[calibration]\nmm_per_px = 0.9\n")
    plan = json.loads(run(capsys, "--sample", "triangle", "--json", "--config", str(cfg),
                          "--beta-deg", "10")[1])
    assert plan["params"]["beta_deg"] == 10.0  # the flag
    assert plan["image"]["mm_per_px"] == 0.3  # the sample's own scale
    plan = json.loads(run(capsys, "--sample", "triangle", "--json", "--config", str(cfg))[1])
    assert plan["params"]["beta_deg"] == 20.0  # the file


def test_annotated_output(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_png = tmp_path / "nut.png"
    code, out, _ = run(capsys, "--sample", "nut", "--out", str(out_png))
    assert code == 0 and f"wrote {out_png}" in out.splitlines()
    drawn = cv2.imread(str(out_png), cv2.IMREAD_COLOR)
    assert drawn is not None
    grey, _ = load_sample("nut")
    # The frame, and on the right a legend panel when no corner of the frame is free.
    assert drawn.shape[0] == 480 and drawn.shape[1] >= 640
    drawn = drawn[:, :640]
    changed = np.any(drawn != cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR), axis=2)
    assert 0.01 < changed.mean() < 0.5
    # Regions are drawn in green: some pixels are clearly green.
    b, g, r = drawn[..., 0].astype(int), drawn[..., 1].astype(int), drawn[..., 2].astype(int)
    assert np.count_nonzero((g > 150) & (g - r > 80) & (g - b > 80)) > 200


def test_out_with_json_keeps_stdout_json(capsys: pytest.CaptureFixture[str],
                                         tmp_path: Path) -> None:
    out_png = tmp_path / "nut.png"
    code, out, err = run(capsys, "--sample", "nut", "--json", "--out", str(out_png))
    assert code == 0 and json.loads(out)["objects"] and f"wrote {out_png}" in err


def test_image_file_with_its_scale(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    cal = Calibration.from_scale(0.5)
    tri = np.array([[160, 60], [240, 190], [80, 190]], float)
    path = tmp_path / "tri.png"
    cv2.imwrite(str(path), render_polygons([[tri]], cal, 640, 480))
    plan = json.loads(run(capsys, str(path), "--mm-per-px", "0.5", "--json")[1])
    assert len(plan["triplets"]) == 1 and plan["pairs"] == []
    assert plan["image"]["path"] == str(path)


def test_blank_image_finds_no_object(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "blank.png"
    cv2.imwrite(str(path), np.full((480, 640), 90, np.uint8))
    code, out, _ = run(capsys, str(path))
    assert code == 0 and "no object found" in out
    plan = json.loads(run(capsys, str(path), "--json")[1])
    assert plan["objects"] == [] and "no object found" in plan["notes"]


def test_large_image_is_downscaled_and_says_so(capsys: pytest.CaptureFixture[str],
                                               tmp_path: Path) -> None:
    cfg = tmp_path / "small.toml"
    cfg.write_text("[vision]\nmax_image_px = 320\n")
    path = tmp_path / "big.png"
    cal = Calibration.from_scale(0.3)
    cv2.imwrite(str(path), render_polygons([[np.array([[60, 40], [130, 40], [130, 100],
                                                       [60, 100]], float)]], cal, 640, 480))
    code, out, _ = run(capsys, str(path), "--config", str(cfg), "--mm-per-px", "0.3")
    assert code == 0 and "note: image: downscaled 640x480 to 320x240" in out
    plan = json.loads(run(capsys, str(path), "--config", str(cfg), "--mm-per-px", "0.3",
                          "--json")[1])
    assert plan["image"]["width"] == 320 and plan["image"]["mm_per_px"] == pytest.approx(0.6)
    # Millimetres stay right: a 70 x 60 mm rectangle.
    assert plan["objects"][0]["area_mm2"] == pytest.approx(4200, rel=0.02)
    assert len(plan["pairs"]) == 2


def test_missing_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = run(capsys, str(tmp_path / "nope.png"))
    one_line_error(code, err, "no such file")


def test_not_an_image(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "notes.png"
    path.write_text("not a picture\n")
    code, _, err = run(capsys, str(path))
    one_line_error(code, err, "not a readable image")


def test_zero_size_image(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "empty.png"
    path.write_bytes(b"")
    code, _, err = run(capsys, str(path))
    one_line_error(code, err, "empty")


@pytest.mark.parametrize(("argv", "fragment"), [
    (["--sample", "nut", "--mm-per-px", "0"], "calibration.mm_per_px"),
    (["--sample", "nut", "--beta-deg", "80"], "planner.beta_deg"),
    (["--sample", "no_such_thing"], "no sample"),
])
def test_bad_values(capsys: pytest.CaptureFixture[str], argv: list[str], fragment: str) -> None:
    code, _, err = run(capsys, *argv)
    one_line_error(code, err, fragment)


def test_bad_config_key(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[planner]\nalpha_dg = 3\n")
    code, _, err = run(capsys, "--sample", "nut", "--config", str(cfg))
    one_line_error(code, err, "unknown key planner.alpha_dg")


def test_image_and_sample_together(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "some.png", "--sample", "nut")
    one_line_error(code, err, "not both")


def test_unwritable_annotation(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = run(capsys, "--sample", "hexagon", "--out", str(tmp_path / "no" / "x.png"))
    one_line_error(code, err, "cannot write")
    code, _, err = run(capsys, "--sample", "hexagon", "--out", str(tmp_path / "x.nope"))
    one_line_error(code, err, "cannot encode")
