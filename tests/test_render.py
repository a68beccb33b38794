"""Offscreen pictures of the 3D rig (software raytracer: no display needed)."""

from matplotlib.image import imread

from cdso_twin import SCENARIOS_DIR
from cdso_twin.cli import main

NOMINAL = str(SCENARIOS_DIR / "nominal_braking.toml")


def test_render_writes_a_picture_of_the_rig(tmp_path):
    out = tmp_path / "rig.png"
    assert main(["render", NOMINAL, "--view", "side", "--size", "480x270", "--out", str(out),
                 "--set", "test.settle_s=0.05"]) == 0
    img = imread(out)
    assert img.shape[:2] == (270, 480)
    rgb = img[..., :3]
    # the rollers are drawn orange: many strongly orange pixels, and the picture is not blank
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    orange = (r > 0.3) & (r > 1.6 * g) & (g > 1.6 * b + 0.05)
    assert orange.sum() > 500
    assert rgb.std() > 0.1
    assert not list(tmp_path.glob("*.tmp.png"))


def test_render_refuses_a_bad_size(tmp_path, capsys):
    assert main(["render", NOMINAL, "--size", "big", "--out", str(tmp_path / "x.png")]) == 2
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()
