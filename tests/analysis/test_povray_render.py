"""POV-Ray scenes rendered with the real POV-Ray: the tree's colours where the tree is.

The scene's camera projects the tree's points to pixels; pixels on projected segment axes
must show the segment's colour, pixels well away from every projected segment the background.
"""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pytest

from savo_gui.analysis.territories import split_territories
from savo_gui.io.povray import (
    MIRROR_COLOURS,
    TERRITORY_COLOURS,
    TRUNK_COLOUR,
    render_povray,
    write_povray_scene,
)
from savo_gui.io.treecsv import read_tree_csv
from savo_gui.model.tree import VascularTree

W, H = 320, 240


def planar_tree() -> VascularTree:
    """A tree in the x-z plane (y = 0), seen face-on from the front (view "anterior")."""
    parent = np.array([-1, 0, 1, 1, 2, 2, 3, 3])
    xyz = np.array(
        [
            [0, 0, 0],
            [0, 0, 12],
            [12, 0, 22],
            [-12, 0, 22],
            [22, 0, 26],
            [14, 0, 36],
            [-22, 0, 26],
            [-14, 0, 36],
        ],
        dtype=float,
    )
    flow = np.array([100.0, 100, 55, 45, 30, 25, 25, 20])
    return VascularTree(xyz, parent, 2.0 * (flow / 100) ** (1 / 3.2), flow, name="planar")


def read_png(path) -> np.ndarray:
    img = mpimg.imread(path)
    return img[..., :3].astype(float)


def classify(rgb: np.ndarray, palette: np.ndarray) -> np.ndarray:
    """Index of the nearest palette colour by chromaticity (colour / its largest channel)."""
    px = rgb / np.maximum(rgb.max(axis=-1, keepdims=True), 1e-6)
    pal = palette / palette.max(axis=1, keepdims=True)
    d = ((px[..., None, :] - pal) ** 2).sum(axis=-1)
    return np.argmin(d, axis=-1)


def samples_on_axes(tree, scene, radius_scale, min_px=2.0, mirror=None):
    """(node, col, row) at 30, 50 and 70 % along each compartment with a projected radius of
    at least ``min_px`` pixels."""
    out = []
    xyz = tree.xyz_mm.copy()
    if mirror is not None:
        xyz[:, 0] = 2 * mirror - xyz[:, 0]
    for i in range(1, tree.n_nodes):
        a, b = xyz[tree.parent[i]], xyz[i]
        for f in (0.3, 0.5, 0.7):
            c, r, d = scene.camera.project(a + f * (b - a))
            rad_px = tree.radius_mm[i] * radius_scale * scene.camera.pixel_scale(d)[0]
            if rad_px >= min_px:
                out.append((i, c[0], r[0]))
    return out


def far_from_tree_mask(tree, scene, radius_scale, margin_px=3.0, mirror=None) -> np.ndarray:
    """Pixels farther than projected radius + margin from every projected compartment."""
    cols, rows = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    far = np.ones((H, W), bool)
    for m in [None] if mirror is None else [None, mirror]:
        xyz = tree.xyz_mm.copy()
        if m is not None:
            xyz[:, 0] = 2 * m - xyz[:, 0]
        c, r, d = scene.camera.project(xyz)
        rad = tree.radius_mm * radius_scale * scene.camera.pixel_scale(d)
        for i in range(1, tree.n_nodes):
            p = tree.parent[i]
            ax, ay, bx, by = c[p], r[p], c[i], r[i]
            vx, vy = bx - ax, by - ay
            t = np.clip(((cols - ax) * vx + (rows - ay) * vy) / (vx * vx + vy * vy), 0, 1)
            dist = np.hypot(cols - ax - t * vx, rows - ay - t * vy)
            far &= dist > max(rad[i], rad[p]) + margin_px
    return far


def test_rendered_tree_shows_territory_colours_on_its_axes_and_background_elsewhere(
    tmp_path, povray_exe
):
    tree = planar_tree()
    terr = split_territories(tree.segments(), 3)
    scene = write_povray_scene(
        tmp_path / "scene",
        tree,
        node_label=terr.node_label,
        k=3,
        view="anterior",
        width=W,
        height=H,
        radius_scale=2.0,
    )
    png, seconds = render_povray(scene)
    img = read_png(png)
    assert img.shape == (H, W, 3)
    palette = np.vstack([TRUNK_COLOUR, TERRITORY_COLOURS[:3]])
    pts = samples_on_axes(tree, scene, 2.0)
    assert len(pts) >= 15
    for node, c, r in pts:
        px = img[int(r), int(c)]
        assert not np.allclose(px, 1.0), f"node {node}: background at ({c:.0f}, {r:.0f})"
        want = terr.node_label[node]
        got = classify(px, palette)
        if want == 0:  # trunk: grey, no hue
            assert px.max() - px.min() < 0.05
        else:
            assert got == want, f"node {node}: pixel {px} is not territory {want}'s colour"
    far = far_from_tree_mask(tree, scene, 2.0)
    assert far.mean() > 0.5
    np.testing.assert_allclose(img[far], 1.0, atol=1.5 / 255)


def test_mirrored_copy_is_drawn_in_the_mirror_palette_at_the_reflected_place(tmp_path, povray_exe):
    tree = planar_tree()
    tree = VascularTree(
        tree.xyz_mm + [30, 0, 0], tree.parent, tree.radius_mm, tree.flow_ml_per_min
    )  # x from 8 to 52 mm: right of the plane x = 0
    terr = split_territories(tree.segments(), 3)
    scene = write_povray_scene(
        tmp_path / "mirror",
        tree,
        node_label=terr.node_label,
        k=3,
        view="anterior",
        width=W,
        height=H,
        radius_scale=2.0,
        mirror_plane_x_mm=0.0,
    )
    img = read_png(render_povray(scene)[0])
    pal = np.vstack([TRUNK_COLOUR, MIRROR_COLOURS[:3]])
    pts = samples_on_axes(tree, scene, 2.0, mirror=0.0)
    assert len(pts) >= 10
    for node, c, r in pts:
        want = terr.node_label[node]
        if want:
            assert classify(img[int(r), int(c)], pal) == want
    own = samples_on_axes(tree, scene, 2.0)
    for node, c, r in own:
        want = terr.node_label[node]
        if want:
            pal_own = np.vstack([TRUNK_COLOUR, TERRITORY_COLOURS[:3]])
            assert classify(img[int(r), int(c)], pal_own) == want
    far = far_from_tree_mask(tree, scene, 2.0, mirror=0.0)
    np.testing.assert_allclose(img[far], 1.0, atol=1.5 / 255)


def test_doubling_radii_widens_the_vessels_in_the_picture(tmp_path, povray_exe):
    tree = planar_tree()
    imgs, scenes = [], []
    for scale in (1.0, 2.0):
        sc = write_povray_scene(
            tmp_path / f"s{scale:g}", tree, view="anterior", width=W, height=H, radius_scale=scale
        )
        scenes.append(sc)
        imgs.append(read_png(render_povray(sc)[0]))
    # the scale-2 scene frames a slightly larger radius; use each scene's own camera
    hits = []
    for img, sc in zip(imgs, scenes):
        a, b = tree.xyz_mm[1], tree.xyz_mm[2]  # the thick left daughter, r = 1.66 mm
        mid = 0.5 * (a + b)
        normal = np.cross(b - a, [0, 1, 0])
        normal /= np.linalg.norm(normal)
        c, r, _ = sc.camera.project(mid + 1.5 * tree.radius_mm[2] * normal)
        hits.append(not np.allclose(img[int(r[0]), int(c[0])], 1.0, atol=2 / 255))
    assert hits == [False, True]


def test_a_real_4000_terminal_tree_renders_with_each_territory_where_it_projects(
    tmp_path, povray_exe, peer_run
):
    tree = read_tree_csv(peer_run)
    terr = split_territories(tree.segments(), 3)
    scene = write_povray_scene(
        tmp_path / "svv",
        tree,
        node_label=terr.node_label,
        k=3,
        view="left",
        width=W,
        height=H,
        radius_scale=2.0,
    )
    img = read_png(render_povray(scene)[0])
    palette = np.vstack([TRUNK_COLOUR, TERRITORY_COLOURS[:3]])
    c, r, _ = scene.camera.project(tree.xyz_mm)
    # outside the projected bounding box (plus the widest radius) there is only background
    pad = (
        2
        * tree.radius_mm.max()
        * scene.camera.pixel_scale(np.linalg.norm(scene.camera.location - tree.xyz_mm.mean(0)))
        + 3
    )
    cols, rows = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    outside = (
        (cols < c.min() - pad)
        | (cols > c.max() + pad)
        | (rows < r.min() - pad)
        | (rows > r.max() + pad)
    )
    assert outside.mean() > 0.2
    np.testing.assert_allclose(img[outside], 1.0, atol=1.5 / 255)
    # every vessel at least a pixel wide is drawn on its axis, mostly in its own colour
    mids = 0.5 * (tree.xyz_mm[1:] + tree.xyz_mm[tree.parent[1:]])
    mc, mr, md = scene.camera.project(mids)
    wide = 2 * tree.radius_mm[1:] * scene.camera.pixel_scale(md) >= 1.0
    assert wide.sum() > 100
    px = img[mr[wide].astype(int), mc[wide].astype(int)]
    assert np.mean(~np.all(px > 0.99, axis=1)) > 0.97
    lab = terr.node_label[1:][wide]
    got = classify(px, palette)
    for t in (1, 2, 3):
        assert np.mean(got[lab == t] == t) > 0.6


def test_legend_shows_each_territory_colour_the_directions_and_a_true_scale_bar(
    tmp_path, povray_exe
):
    from savo_gui.io.povray import _Overlay, orientation_names, scale_bar_mm

    tree = planar_tree()
    terr = split_territories(tree.segments(), 3)
    w, h = 640, 480
    kw = dict(node_label=terr.node_label, k=3, view="anterior", width=w, height=h)
    bare = write_povray_scene(tmp_path / "bare", tree, **kw)
    scene = write_povray_scene(tmp_path / "legend", tree, legend=True, **kw)
    img = read_png(render_povray(scene)[0])
    plain = read_png(render_povray(bare)[0])
    # seen from the front, the patient's right is on the picture's left
    assert orientation_names(scene.camera) == {
        "left": "Right", "right": "Left", "top": "Superior", "bottom": "Inferior"
    }  # fmt: skip
    text = scene.pov_path.read_text()
    for word in ("Right", "Left", "Superior (up)", "Inferior (down)", "territory 1"):
        assert f'"{word}' in text
    # the colour key: a swatch of each territory's colour, top left, one row each
    th = h / 40
    palette = np.vstack([TRUNK_COLOUR, TERRITORY_COLOURS[:3]])
    for row, want in enumerate((1, 2, 3)):
        r = int(th + row * 1.5 * th + th / 2)
        px = img[r, int(1.5 * th)]
        assert classify(px, palette) == want and px.max() - px.min() > 0.3, (row, px)
    # the scale bar: a dark run along its row as long as the bar's mm at the tree's depth
    ov = _Overlay(scene.camera, 0.5 * (tree.xyz_mm.min(axis=0) + tree.xyz_mm.max(axis=0)))
    length = scale_bar_mm(ov.mm_per_px, w)
    r = int(round(h - th - 0.3 * th))
    dark = np.flatnonzero(img[r, : w // 2].max(axis=-1) < 0.5)
    assert dark.size
    assert (dark.max() - dark.min() + 1) == pytest.approx(length / ov.mm_per_px, abs=3)
    assert dark.min() == pytest.approx(th, abs=2)
    # the tree is drawn exactly as without the legend: the legend stays in the margins
    on_tree = np.abs(plain - 1.0).max(axis=-1) > 0.02
    np.testing.assert_allclose(img[on_tree], plain[on_tree], atol=2 / 255)
