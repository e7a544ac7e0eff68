"""Previews: the lightmap seen from a camera through the GLB, the contact sheet, the CLI."""

from __future__ import annotations

import numpy as np
import pytest
from test_cli import run

from baker import shapes
from baker.config import config_from_dict
from baker.images import decode_image
from baker.pipeline import bake
from baker.preview import (Camera, contact_sheet, framing_camera, lightmap_view,
                           read_lightmapped)


@pytest.fixture(scope="module")
def demo_glb(tmp_path_factory):
    out = tmp_path_factory.mktemp("preview")
    result = bake(shapes.demo_scene(), config_from_dict({"horizon": {"directions": 8}}),
                  out_dir=out)
    return out / "demo.glb", result


def _projected(camera: Camera, points: np.ndarray) -> np.ndarray:
    """(N, 2) pixel coordinates of glTF-frame points."""
    eye = np.asarray(camera.position)
    forward = np.asarray(camera.target) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, camera.up)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rel = points - eye
    depth = rel @ forward
    tan = np.tan(np.radians(camera.fov) / 2)
    x = rel @ right / depth / (tan * camera.width / camera.height)
    y = rel @ up / depth / tan
    return np.column_stack([(x + 1) / 2 * camera.width, (1 - y) / 2 * camera.height])


def test_the_framing_camera_keeps_every_corner_in_the_picture_and_fills_it():
    lo, hi = np.array([-30.0, 0, -30]), np.array([30.0, 12, 30])
    camera = framing_camera(lo, hi, 640, 480)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    pixels = _projected(camera, corners)
    assert (pixels >= 0).all() and (pixels[:, 0] <= 640).all() and (pixels[:, 1] <= 480).all()
    # as near as it can be: some corner about the 5% margin from an edge
    margin = np.minimum(np.minimum(pixels[:, 0], 640 - pixels[:, 0]) / 320,
                        np.minimum(pixels[:, 1], 480 - pixels[:, 1]) / 240)
    assert margin.min() < 0.1


def test_the_view_samples_the_baked_texel_under_each_pixel(demo_glb):
    """Looking straight down at open ground, each pixel shows the visibility baked for
    the texel at that point of the ground."""
    glb, result = demo_glb
    lightmapped = read_lightmapped(glb)
    camera = Camera(position=(20.0, 80.0, -20.0), target=(20.0, 0.0, -20.0),
                    up=(0.0, 0.0, -1.0), fov=10.0, width=64, height=64)
    view = lightmap_view(lightmapped, camera)
    assert not np.isnan(view).any()  # the ground fills the view
    # ground about 10 m from the building's corner: each pixel's point of the ground
    # (straight below the camera, y up: the point (x, -z) in the z-up world) shows the
    # visibility of the baked texel nearest it
    texels = result.texels.position + result.centre
    ground = np.flatnonzero((texels[:, 2] < 0.01)
                            & (np.abs(texels[:, :2] - [20.0, 20.0]).max(axis=1) < 10))
    half = 80.0 * np.tan(np.radians(5.0))
    centres = (np.arange(64) + 0.5) / 64 * 2 - 1
    x = 20.0 + centres[None, :] * half  # image columns run along +x (right)
    y = 20.0 - centres[:, None] * half  # up is -z_gltf, +y: rows run down towards -y
    points = np.stack(np.broadcast_arrays(x, y), axis=-1).reshape(-1, 2)
    nearest = np.argmin(np.linalg.norm(points[:, None] - texels[ground][None, :, :2],
                                       axis=2), axis=1)
    difference = np.abs(view.ravel() - result.visibility[ground][nearest])
    # (nearest texel against bilinear: most of a texel's gradient at worst)
    assert np.median(difference) < 2 / 255 and np.percentile(difference, 99) < 0.03


def test_contact_sheet_has_each_page_with_outlines_and_a_colour_bar(demo_glb):
    lightmapped = read_lightmapped(demo_glb[0])
    sheet = contact_sheet(lightmapped)
    assert sheet.shape[0] >= 512 and sheet.shape[2] == 3
    assert (sheet == 1.0).all(axis=2).sum() > 100  # white chart outlines
    bar = sheet[:, -4]
    assert np.all(np.diff(bar.sum(axis=1)) <= 1e-9)  # bright at the top, dark at the bottom


def test_cli_preview_writes_the_view_and_the_sheet(demo_glb, tmp_path):
    glb, _ = demo_glb
    proc = run("preview", glb, "-o", tmp_path / "view.png", "--atlas", tmp_path / "atlas.png",
               "--size", "160x120", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    view = decode_image((tmp_path / "view.png").read_bytes(), "image/png")
    assert view.shape == (120, 160, 4)
    expected = lightmap_view(read_lightmapped(glb), framing_camera(
        *read_lightmapped(glb).bounds, 160, 120))
    np.testing.assert_array_equal(view[..., 3] > 0.5, ~np.isnan(expected))
    np.testing.assert_allclose(view[..., 0][~np.isnan(expected)],
                               expected[~np.isnan(expected)], atol=0.5 / 255 + 1e-6)
    assert decode_image((tmp_path / "atlas.png").read_bytes(), "image/png").shape[0] >= 512
    # baker's own picture is replaced; a scene without a lightmap is baked first
    again = run("preview", "-o", tmp_path / "view.png", "--size", "64x48", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert decode_image((tmp_path / "view.png").read_bytes(), "image/png").shape == (48, 64, 4)


@pytest.mark.parametrize("args,message", [
    (["-o", "{t}/mine.png"], "mine.png: exists and baker did not write it"),
    (["-o", "{t}/view.jpg"], "view.jpg: a preview is a PNG; name the file .png"),
    (["-o", "{t}/view.png", "--size", "big"], "--size big: expected WIDTHxHEIGHT"),
    (["-o", "{t}/view.png", "--elevation", "90"], "--elevation 90: expected degrees"),
    (["-o", "{t}/nowhere/view.png"], "nowhere: no such folder for the picture"),
    (["{t}/missing.glb", "-o", "{t}/view.png"], "missing.glb: no such file"),
    (["-o", "{t}/view.png", "--atlas", "{t}/view.png"], "the same file as -o; name two files"),
    (["-o", "{t}/view.png", "--azimuth", "inf"], "--azimuth inf: expected a finite number"),
])
def test_cli_preview_refuses_bad_input_in_one_line(tmp_path, args, message):
    (tmp_path / "mine.png").write_bytes(b"the user's own picture")
    proc = run("preview", *[a.format(t=tmp_path) for a in args], cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert (tmp_path / "mine.png").read_bytes() == b"the user's own picture"
    assert not (tmp_path / "view.png").exists()


def test_bake_preview_publishes_both_pictures_and_a_plain_bake_removes_them(tmp_path):
    out = tmp_path / "out"
    proc = run("bake", "-o", out, "--preview", "--set", "directions=4", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out / 'demo.preview.png'}" in proc.stdout
    for name in ("demo.preview.png", "demo.atlas.png"):
        assert (out / name).is_file()
    again = run("bake", "-o", out, "--set", "directions=4", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    # they pictured the previous result: gone with it
    assert not (out / "demo.preview.png").exists() and not (out / "demo.atlas.png").exists()
