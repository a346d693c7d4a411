"""POV-Ray scenes of a tree, as the paper's figures were made ("rendered with POV-ray").

:func:`write_povray_scene` writes a complete scene (``.pov``) and its render settings
(``.ini``): every compartment as a cylinder (a cone inside an unbranched chain where the radius
changes), a sphere at every point to round the joints, territory or radius colours, a
perspective camera and two lights framing the tree. Options: radius doubling (the paper doubles
radii "to improve visibility") and mirroring about the mid-sagittal plane (the paper's
symmetrised pictures; the mirrored territories take a second palette, as the paper's figure
shows the MCA in yellow and blue).

:func:`render_povray` runs the real POV-Ray (Debian package ``povray``) on the scene.
:class:`Camera` holds the exact camera written to the scene and projects world points to pixel
coordinates with the same ray model (``direction + x right + y up``, x and y in [-1/2, 1/2]),
so a picture can be checked against the tree.
"""

from __future__ import annotations

import codecs
import os
import re
import shutil
import subprocess
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from savo_gui.analysis.territories_anatomy import MIRROR_COLOURS, TERRITORY_COLOURS, TRUNK_COLOUR
from savo_gui.model.forest import Forest, inlet_colour
from savo_gui.model.tree import VascularTree

from ..core.atomic import atomic_write_text

__all__ = [
    "Camera",
    "VIEWS",
    "frame_camera",
    "TERRITORY_COLOURS",
    "MIRROR_COLOURS",
    "TRUNK_COLOUR",
    "territory_colours",
    "radius_colours",
    "PovScene",
    "write_povray_scene",
    "render_povray",
    "find_povray",
    "PovRayError",
    "PovRayCancelled",
    "orientation_names",
    "scale_bar_mm",
]

# view name -> (viewing direction, up), world RAS mm (x right, y anterior, z superior)
VIEWS = {
    "left": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),  # seen from the left side
    "right": ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "anterior": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),  # seen from the front
    "posterior": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "superior": ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),  # from above, anterior up
    "inferior": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),  # from below (the paper's bottom view)
}

# the paper's territory colours (MCA yellow / blue, ACA green / cyan, PCA purple / red), kept
# with the territory names in analysis.territories_anatomy


class PovRayError(RuntimeError):
    """POV-Ray is missing or failed; the message carries its last output lines."""


class PovRayCancelled(PovRayError):
    """The render was cancelled (:func:`render_povray`'s ``cancel``)."""


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    if not n > 0:
        raise ValueError(f"vector must be non-zero, got {v}")
    return v / n


@dataclass
class Camera:
    """A perspective camera given by explicit vectors, as written to the scene.

    A ray leaves ``location`` along ``direction + x right + y up`` with x, y in [-1/2, 1/2]
    (x to the image's right, y up); ``direction`` is a unit vector and ``|right| / |up|`` is
    ``width / height`` so pixels are square.
    """

    location: np.ndarray
    direction: np.ndarray
    right: np.ndarray
    up: np.ndarray
    width: int
    height: int

    def project(self, points_mm) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixel column, row (continuous, 0 at the image's top-left corner) and depth."""
        p = np.atleast_2d(np.asarray(points_mm, dtype=np.float64)) - self.location
        t = p @ self.direction
        rn = np.linalg.norm(self.right)
        un = np.linalg.norm(self.up)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = (p @ (self.right / rn)) / (t * rn)
            y = (p @ (self.up / un)) / (t * un)
        return (x + 0.5) * self.width, (0.5 - y) * self.height, t

    def pixel_scale(self, depth) -> np.ndarray:
        """Pixels per mm at ``depth`` mm in front of the camera (across the view)."""
        return self.width / (np.linalg.norm(self.right) * np.asarray(depth, dtype=np.float64))

    def pov(self) -> str:
        return (
            "camera {\n  perspective\n"
            f"  location {_vec(self.location)}\n  direction {_vec(self.direction)}\n"
            f"  right {_vec(self.right)}\n  up {_vec(self.up)}\n}}\n"
        )


def frame_camera(
    points_mm,
    pad_mm: float = 0.0,
    *,
    view: str = "left",
    view_dir=None,
    up=None,
    width: int = 1600,
    height: int = 1200,
    fov_deg: float = 30.0,
    margin: float = 1.05,
) -> Camera:
    """A camera looking along ``view_dir`` that frames every point (plus ``pad_mm``).

    Parameters
    ----------
    points_mm : (n, 3) array
        What must be in view.
    pad_mm : float
        Extra room around the points (the largest drawn radius).
    view : str
        One of :data:`VIEWS` (RAS world axes), used unless ``view_dir`` is given.
    view_dir, up : 3-vectors, optional
        Custom viewing direction and up vector (up is made orthogonal to view_dir).
    width, height : int
        Image size in pixels.
    fov_deg : float
        Field of view across the shorter image side.
    margin : float
        Bounding-sphere radius is multiplied by this.
    """
    if view_dir is None:
        if view not in VIEWS:
            raise ValueError(f"view must be one of {sorted(VIEWS)}, got {view!r}")
        view_dir, dflt_up = VIEWS[view]
        up = dflt_up if up is None else up
    d = _unit(view_dir)
    u = np.asarray((0.0, 0.0, 1.0) if up is None else up, dtype=np.float64)
    u = u - (u @ d) * d
    if np.linalg.norm(u) < 1e-9:
        raise ValueError("up must not be parallel to the viewing direction")
    u = _unit(u)
    r = np.cross(d, u)  # looking along d with u up, the image's right (right-handed world)
    pts = np.atleast_2d(np.asarray(points_mm, dtype=np.float64))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = 0.5 * (lo + hi)
    rad = float(np.sqrt(((pts - centre) ** 2).sum(axis=1)).max()) + pad_mm
    rad = max(rad, 1e-3) * margin
    half = np.radians(fov_deg) / 2.0
    dist = rad / np.sin(half)
    aspect = width / height
    if aspect >= 1:
        uh, rh = np.tan(half), np.tan(half) * aspect
    else:
        rh, uh = np.tan(half), np.tan(half) / aspect
    return Camera(
        location=centre - dist * d,
        direction=d,
        right=r * 2 * rh,
        up=u * 2 * uh,
        width=int(width),
        height=int(height),
    )


def territory_colours(labels, k: int) -> np.ndarray:
    """RGB in [0, 1] per label: 0 grey (trunk), 1..k the palette, k+1..2k the mirror palette."""
    labels = np.asarray(labels, dtype=np.int64)
    out = np.tile(TRUNK_COLOUR, (labels.size, 1))
    own = (labels >= 1) & (labels <= k)
    mir = labels > k
    out[own] = TERRITORY_COLOURS[(labels[own] - 1) % len(TERRITORY_COLOURS)]
    out[mir] = MIRROR_COLOURS[(labels[mir] - k - 1) % len(MIRROR_COLOURS)]
    return out


def radius_colours(radius_mm, cmap: str = "viridis", levels: int = 64) -> np.ndarray:
    """RGB per radius on a log scale between the smallest and largest non-zero radius,
    quantised to ``levels`` colours (matplotlib colormap ``cmap``)."""
    from matplotlib import colormaps

    r = np.asarray(radius_mm, dtype=np.float64)
    pos = r > 0
    out = np.zeros((r.size, 3))
    if not np.any(pos):
        return out
    lr = np.log(r[pos])
    span = lr.max() - lr.min()
    t = (lr - lr.min()) / span if span > 0 else np.full(lr.size, 0.5)
    q = np.round(t * (levels - 1)) / (levels - 1)
    out[pos] = colormaps[cmap](q)[:, :3]
    return out


def _vec(v) -> str:
    return "<{:.6f},{:.6f},{:.6f}>".format(*(float(c) for c in v))


@dataclass
class PovScene:
    """A written scene: the ``.pov`` and ``.ini`` files, where the picture will go, and the
    camera used."""

    pov_path: Path
    ini_path: Path
    png_path: Path
    camera: Camera
    n_objects: int


def _geometry(tree: VascularTree, rgb: np.ndarray, scale: float, sign_x: float, plane: float):
    """(kind, a, ra, b, rb, colour index) per primitive; rgb is per node."""
    xyz = tree.xyz_mm.copy()
    if sign_x < 0:
        xyz[:, 0] = 2 * plane - xyz[:, 0]
    r = tree.radius_mm * scale
    par = tree.parent
    prims = []
    in_chain = np.zeros(tree.n_nodes, dtype=bool)
    in_chain[1:] = (par[1:] > 0) & (tree.n_children[np.maximum(par[1:], 0)] == 1)
    length = tree.compartment_length_mm
    for i in range(1, tree.n_nodes):
        if r[i] <= 0:
            continue
        p = par[i]
        if length[i] > 1e-9:
            if in_chain[i] and r[p] > 0 and abs(r[p] - r[i]) > 1e-9:
                prims.append(("cone", xyz[p], r[p], xyz[i], r[i], i))
            else:
                prims.append(("cylinder", xyz[p], r[i], xyz[i], r[i], i))
        prims.append(("sphere", xyz[i], r[i], None, None, i))
    return prims, xyz


# world axis (RAS) -> anatomical name of its positive and negative direction
_ANATOMY = (("Right", "Left"), ("Anterior", "Posterior"), ("Superior", "Inferior"))


def orientation_names(camera: Camera) -> dict[str, str]:
    """Anatomical names of the picture's four edges (``left``, ``right``, ``top``,
    ``bottom``) for RAS world coordinates: the body direction each edge lies towards."""
    out = {}
    for edge, v, sign in (
        ("right", camera.right, 1),
        ("left", camera.right, -1),
        ("top", camera.up, 1),
        ("bottom", camera.up, -1),
    ):
        v = sign * np.asarray(v, dtype=np.float64)
        ax = int(np.argmax(np.abs(v)))
        out[edge] = _ANATOMY[ax][0 if v[ax] > 0 else 1]
    return out


def scale_bar_mm(mm_per_px: float, width_px: int) -> float:
    """A round length (1, 2 or 5 x 10^k mm) close to a sixth of the picture's width."""
    target = mm_per_px * width_px / 6.0
    k = np.floor(np.log10(target))
    for m in (5.0, 2.0, 1.0):
        if m * 10**k <= target:
            return float(m * 10**k)
    return float(10**k)


class _Overlay:
    """Flat objects placed by pixel position in the plane through ``centre`` facing the camera
    (the depth of the tree's centre), so that a length there is a length in the tree."""

    def __init__(self, cam: Camera, centre):
        self.cam = cam
        self.t0 = float((np.asarray(centre) - cam.location) @ cam.direction)
        self.mm_per_px = float(np.linalg.norm(cam.right) * self.t0 / cam.width)
        self.r = cam.right / np.linalg.norm(cam.right)
        self.u = cam.up / np.linalg.norm(cam.up)
        self.lines: list[str] = []

    def at(self, col: float, row: float) -> np.ndarray:
        x, y = col / self.cam.width - 0.5, 0.5 - row / self.cam.height
        c = self.cam
        return c.location + self.t0 * (c.direction + x * c.right + y * c.up)

    def _matrix(self, size_px: float, p) -> str:
        s = size_px * self.mm_per_px
        r, u, d = self.r * s, self.u * s, self.cam.direction * s
        vals = (*r, *u, *d, *p)
        return "matrix <" + ",".join(f"{v:.6f}" for v in vals) + ">"

    def text(self, s: str, col: float, row: float, h_px: float, *, align: str = "left"):
        """``s`` with its baseline at pixel row ``row``, starting (or ending) at ``col``."""
        if align == "right":
            col -= 0.52 * h_px * len(s)  # internal font 2: about half an em per character
        esc = s.replace("\\", "\\\\").replace('"', '\\"')
        self.lines.append(
            f'text {{ internal 2 "{esc}" 0.01, 0 pigment {{ rgb <0,0,0> }} '
            f"finish {{ F_FLAT }} {self._matrix(h_px, self.at(col, row))} }}"
        )

    def swatch(self, rgb, col: float, row: float, size_px: float):
        """A square of colour ``rgb``, its top-left corner at (col, row)."""
        self.lines.append(
            f"box {{ <0,-1,0>, <1,0,0.01> pigment {{ rgb {_vec(rgb)} }} finish {{ F_FLAT }} "
            f"{self._matrix(size_px, self.at(col, row))} }}"
        )

    def bar(self, col: float, row: float, length_mm: float, thick_px: float):
        a = self.at(col, row)
        b = a + self.r * length_mm
        self.lines.append(
            f"cylinder {{ {_vec(a)}, {_vec(b)}, {0.5 * thick_px * self.mm_per_px:.6f} "
            "pigment { rgb <0,0,0> } finish { F_FLAT } }"
        )


def _legend_lines(cam: Camera, centre, key: list[tuple[str, np.ndarray]], radius_scale) -> list:
    """The legend: the colour key (top left), the anatomical direction of each edge, a scale
    bar (bottom left) measured in the plane through the tree's centre."""
    ov = _Overlay(cam, centre)
    w, h = cam.width, cam.height
    th = max(10.0, h / 40.0)  # text height, px
    pad = th
    for i, (label, rgb) in enumerate(key):
        row = pad + i * 1.5 * th
        ov.swatch(rgb, pad, row, th)
        ov.text(label, pad + 1.6 * th, row + th * 0.85, th)
    names = orientation_names(cam)
    ov.text(names["left"], pad, h / 2, th)
    ov.text(names["right"], w - pad, h / 2, th, align="right")
    ov.text(f"{names['top']} (up)", w - pad, pad + th, th, align="right")
    ov.text(f"{names['bottom']} (down)", w - pad, h - pad, th, align="right")
    length = scale_bar_mm(ov.mm_per_px, w)
    ov.bar(pad, h - pad - 0.3 * th, length, max(2.0, th / 3))
    note = "" if radius_scale == 1 else f" (radii x{radius_scale:g})"
    ov.text(f"{length:g} mm{note}", pad, h - pad - th, th)
    return ["#declare F_FLAT = finish { ambient 1 diffuse 0 }", *ov.lines]


def _colour_key(colour_by, node_rgb, lab, kk, mirrored, radius_mm) -> list:
    """(label, colour) rows of the key for the colouring used (none for explicit colours)."""
    if node_rgb is not None:
        return []
    if colour_by == "radius":
        r = radius_mm[radius_mm > 0]
        if r.size == 0:
            return []
        levels = np.geomspace(r.max(), r.min(), 5)
        rgb = radius_colours(np.concatenate([levels, [r.min(), r.max()]]))[:5]
        return [(f"radius {v:.2g} mm", c) for v, c in zip(levels, rgb)]
    present = sorted(int(v) for v in np.unique(lab) if v > 0)
    rows = [(f"territory {t}", territory_colours([t], kk)[0]) for t in present]
    if mirrored:
        rows += [(f"territory {t}, mirror", territory_colours([t + kk], kk)[0]) for t in present]
    if np.any(lab == 0) or not present:
        rows.append(("trunk (above the split)", TRUNK_COLOUR))
    return rows


def _tree_colours(tree, node_label, k, colour_by, node_rgb, mirrored):
    """Colours per node of a tree and of its mirror copy, and the legend's key."""
    n = tree.n_nodes
    if node_rgb is not None:
        rgb = np.asarray(node_rgb, dtype=np.float64)
        if rgb.shape != (n, 3):
            raise ValueError(f"node_rgb must have shape ({n}, 3)")
        return rgb, rgb, _colour_key(colour_by, node_rgb, None, 0, False, tree.radius_mm)
    if colour_by == "radius":
        rgb = radius_colours(tree.radius_mm)
        return rgb, rgb, _colour_key(colour_by, None, None, 0, False, tree.radius_mm)
    if colour_by == "inlet":  # one tree, one inlet: the first inlet's colour
        rgb = np.tile(inlet_colour(0), (n, 1))
        return rgb, rgb, [(str(tree.meta.get("inlet", "root")), np.array(inlet_colour(0)))]
    if colour_by == "territory":
        lab = np.zeros(n, dtype=np.int64) if node_label is None else np.asarray(node_label)
        kk = int(lab.max()) if k is None else int(k)
        rgb = territory_colours(lab, kk)
        rgb_m = territory_colours(np.where(lab > 0, lab + kk, 0), kk)
        return rgb, rgb_m, _colour_key("territory", None, lab, kk, mirrored, tree.radius_mm)
    raise ValueError(f"colour_by must be 'territory', 'radius' or 'inlet', got {colour_by!r}")


def _forest_parts(forest: Forest, colour_by: str, node_rgb):
    """(tree, colours, mirror colours) per tree of a forest, and the legend's key."""
    trees = forest.trees
    if node_rgb is not None:
        rgbs = [np.asarray(c, dtype=np.float64) for c in node_rgb]
        if len(rgbs) != len(trees) or any(c.shape != (t.n_nodes, 3) for c, t in zip(rgbs, trees)):
            raise ValueError("node_rgb of a forest: one (n, 3) array per tree")
        return [(t, c, c) for t, c in zip(trees, rgbs)], []
    if colour_by == "radius":
        allr = np.concatenate([t.radius_mm for t in trees])
        cols = np.split(radius_colours(allr), np.cumsum([t.n_nodes for t in trees])[:-1])
        return [(t, c, c) for t, c in zip(trees, cols)], _colour_key(
            "radius", None, None, 0, False, allr
        )
    if colour_by not in ("inlet", "territory"):
        raise ValueError(f"colour_by must be 'inlet', 'territory' or 'radius', got {colour_by!r}")
    # a forest's own colours are its inlets' (territory colours come as node_rgb)
    parts = [
        (
            t,
            np.tile(inlet_colour(k, forest.names[k]), (t.n_nodes, 1)),
            np.tile(inlet_colour(k, forest.names[k]), (t.n_nodes, 1)),
        )
        for k, t in enumerate(trees)
    ]
    key = [(inl.name, np.array(inlet_colour(k, inl.name))) for k, inl in enumerate(forest.inlets)]
    return parts, key


def write_povray_scene(
    path: str | os.PathLike,
    tree: VascularTree | Forest,
    *,
    node_label: np.ndarray | None = None,
    k: int | None = None,
    colour_by: str = "territory",
    node_rgb: np.ndarray | None = None,
    radius_scale: float = 1.0,
    mirror_plane_x_mm: float | None = None,
    view: str = "left",
    view_dir=None,
    up=None,
    width: int = 1600,
    height: int = 1200,
    fov_deg: float = 30.0,
    background=(1.0, 1.0, 1.0),
    antialias: bool = True,
    legend: bool = False,
    colour_key: list | None = None,
) -> PovScene:
    """Write ``<path>.pov`` and ``<path>.ini`` (``path`` without or with a ``.pov`` suffix).

    Parameters
    ----------
    tree : VascularTree or Forest
        The tree (positions and compartment radii in mm), or a forest: every tree drawn,
        by default (``colour_by="inlet"``, or ``"territory"`` without ``node_rgb``) each in
        its inlet's colour (:func:`~savo_gui.model.forest.inlet_colour`) with the inlets'
        names in the legend; ``node_rgb`` then gives one (n, 3) array per tree.
    node_label, k :
        Territory of each node's compartment (0 trunk, 1..k) and the number of territories,
        for ``colour_by="territory"`` (without labels every vessel is drawn in the trunk
        colour).
    colour_by : {"territory", "radius", "inlet"}
        Territory palettes, or a log-radius colormap (viridis); ``"inlet"`` for a forest.
    node_rgb : (n, 3) array, optional
        Explicit colours per node (overrides ``colour_by``); the mirror copy uses them too.
    radius_scale : float
        Multiply every radius (the paper's figures double them: 2.0).
    mirror_plane_x_mm : float, optional
        Also draw the tree reflected about x = this value (MNI mid-sagittal plane: 0).
    view, view_dir, up, width, height, fov_deg :
        Camera (see :func:`frame_camera`); it frames everything drawn.
    background : RGB
        Background colour (default white).
    antialias : bool
        Ask POV-Ray for anti-aliasing in the ``.ini``.
    legend : bool
        Draw a legend in the picture's margins, which the tree never reaches (the camera frames
        its bounding sphere within the shorter side): the colour key (territories, or radius
        steps) at the top left, the anatomical direction of each edge (RAS world coordinates,
        as the views), and a scale bar at the bottom left, true in the plane through the
        tree's centre facing the camera (nearer parts look larger: perspective).
    colour_key : list of (label, rgb), optional
        The legend's colour key, instead of the one ``colour_by`` gives (for ``node_rgb``).
    """
    path = Path(path)
    stem = path.with_suffix("") if path.suffix == ".pov" else path
    pov_path, ini_path, png_path = (stem.with_suffix(s) for s in (".pov", ".ini", ".png"))
    if isinstance(tree, Forest):
        parts, key_rows = _forest_parts(tree, colour_by, node_rgb)
        title = f"{tree.name}, {tree.n_inlets} inlets ({', '.join(tree.names)})"
        n_points = sum(t.n_nodes for t in tree.trees)
        r_max = max(float(t.radius_mm.max()) for t in tree.trees)
    else:
        rgb, rgb_m, key_rows = _tree_colours(
            tree, node_label, k, colour_by, node_rgb, mirror_plane_x_mm is not None
        )
        parts = [(tree, rgb, rgb_m)]
        title, n_points, r_max = tree.name, tree.n_nodes, float(tree.radius_mm.max())
    if colour_key is not None:
        key_rows = list(colour_key)
    plane = 0.0 if mirror_plane_x_mm is None else float(mirror_plane_x_mm)
    all_prims, all_pts = [], []
    palette: dict[tuple, int] = {}
    for t, rgb, rgb_m in parts:
        copies = [(rgb, 1.0)]
        if mirror_plane_x_mm is not None:
            copies.append((rgb_m, -1.0))
        for cols, sign in copies:
            prims, xyz = _geometry(t, cols, radius_scale, sign, plane)
            all_pts.append(xyz)
            for pr in prims:
                key = tuple(np.round(cols[pr[5]], 4))
                ci = palette.setdefault(key, len(palette))
                all_prims.append((*pr[:5], ci))
    pts = np.vstack(all_pts)
    cam = frame_camera(
        pts,
        r_max * radius_scale,
        view=view,
        view_dir=view_dir,
        up=up,
        width=width,
        height=height,
        fov_deg=fov_deg,
    )
    centre = pts.mean(axis=0)
    cam_dist = float(np.linalg.norm(cam.location - centre))
    upv = cam.up / np.linalg.norm(cam.up)
    rightv = cam.right / np.linalg.norm(cam.right)
    key_light = cam.location + cam_dist * (0.5 * upv - 0.3 * rightv)
    fill_light = cam.location + cam_dist * (-0.4 * upv + 0.5 * rightv)
    out = [
        f"// SAVO Studio: {title}, {n_points} points",
        f"// radius x{radius_scale:g}"
        + ("" if mirror_plane_x_mm is None else f", mirrored about x = {plane:g} mm"),
        "// world coordinates in mm (the tree's frame); camera vectors given explicitly",
        "#version 3.7;",
        "global_settings { assumed_gamma 1.0 ambient_light rgb <1,1,1> }",
        f"background {{ rgb {_vec(background)} }}",
        cam.pov(),
        f"light_source {{ {_vec(key_light)} color rgb <0.85,0.85,0.85> shadowless }}",
        f"light_source {{ {_vec(fill_light)} color rgb <0.35,0.35,0.35> shadowless }}",
        "#declare F_VESSEL = finish { ambient 0.3 diffuse 0.7 specular 0.1 roughness 0.05 }",
    ]
    for key, ci in palette.items():
        out.append(
            f"#declare T{ci} = texture {{ pigment {{ rgb {_vec(key)} }} finish {{ F_VESSEL }} }}"
        )
    out.append("union {")
    for kind, a, ra, b, rb, ci in all_prims:
        if kind == "sphere":
            out.append(f"  sphere {{ {_vec(a)}, {ra:.6f} texture {{ T{ci} }} }}")
        elif kind == "cylinder":
            out.append(f"  cylinder {{ {_vec(a)}, {_vec(b)}, {ra:.6f} texture {{ T{ci} }} }}")
        else:
            out.append(f"  cone {{ {_vec(a)}, {ra:.6f}, {_vec(b)}, {rb:.6f} texture {{ T{ci} }} }}")
    out.append("}")
    if legend:
        out.append("// legend: colour key, orientation, scale bar (in the plane of the centre)")
        centre_box = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        out += _legend_lines(cam, centre_box, key_rows, radius_scale)
    atomic_write_text(pov_path, "\n".join(out) + "\n")
    ini = [
        f"Input_File_Name={pov_path.name}",
        f"Output_File_Name={png_path.name}",
        "Output_File_Type=N",
        f"Width={int(width)}",
        f"Height={int(height)}",
        f"Antialias={'On' if antialias else 'Off'}",
        "Antialias_Threshold=0.3",
        "Display=Off",
        "Verbose=Off",
    ]
    atomic_write_text(ini_path, "\n".join(ini) + "\n")
    return PovScene(pov_path, ini_path, png_path, cam, len(all_prims))


def find_povray(executable: str = "povray") -> str:
    """The path of the POV-Ray program, or :class:`PovRayError` saying how to install it."""
    exe = shutil.which(executable)
    if exe is None:
        raise PovRayError(
            f"POV-Ray is not installed (no {executable!r} program found): install it (the "
            "Debian/Ubuntu package povray: sudo apt-get install povray) and try again"
        )
    return exe


#: POV-Ray's verbose progress line (``+V``), e.g. "Rendered 1024 of 1920000 pixels (0%)"
_PROGRESS = re.compile(r"Rendered (\d+) of (\d+) pixels")


def render_povray(
    scene: PovScene,
    *,
    executable: str = "povray",
    timeout_s: float | None = None,
    progress: Callable[[float], None] | None = None,
    cancel: threading.Event | None = None,
) -> tuple[Path, float]:
    """Render ``scene`` with POV-Ray; returns the picture's path and the wall time in s.

    POV-Ray runs in the scene's folder (its default file-access policy allows writing
    there). Raises :class:`PovRayError` if POV-Ray is not installed or fails, and
    :class:`PovRayCancelled` (one) when ``cancel`` is set before it has finished (POV-Ray is
    then stopped and no picture is left).

    Parameters
    ----------
    progress : callable, optional
        Called (in this thread) with the fraction of pixels rendered, as POV-Ray reports it.
    cancel : threading.Event, optional
        Set it (from another thread) to stop the render.
    """
    exe = find_povray(executable)
    scene.png_path.unlink(missing_ok=True)  # never report a stale picture as this render
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [exe, scene.ini_path.name] + (["+V"] if progress is not None else []),
        cwd=scene.ini_path.parent,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,  # POV-Ray writes its messages and progress to stderr
    )
    tail: deque[str] = deque(maxlen=15)
    done = [0.0]
    reader = threading.Thread(target=_read_output, args=(proc.stdout, tail, done), daemon=True)
    reader.start()
    reported = -1.0
    while True:
        try:
            proc.wait(timeout=0.1)
            break
        except subprocess.TimeoutExpired:
            pass
        if progress is not None and done[0] != reported:
            reported = done[0]
            progress(reported)
        late = timeout_s is not None and time.perf_counter() - t0 > timeout_s
        if late or (cancel is not None and cancel.is_set()):
            proc.kill()
            proc.wait()
            reader.join(5.0)
            scene.png_path.unlink(missing_ok=True)  # a partial picture is no picture
            if late:
                raise subprocess.TimeoutExpired(proc.args, timeout_s)
            raise PovRayCancelled(f"the POV-Ray render of {scene.pov_path} was cancelled")
    reader.join(5.0)
    dt = time.perf_counter() - t0
    if proc.returncode != 0 or not scene.png_path.exists():
        lines = "\n".join(tail)
        raise PovRayError(f"POV-Ray failed on {scene.pov_path} (exit {proc.returncode}):\n{lines}")
    if progress is not None:
        progress(1.0)
    return scene.png_path, dt


def _read_output(stream, tail: deque, done: list) -> None:
    """Keep POV-Ray's last lines (apart from its progress lines, which end in a carriage
    return) and the fraction of pixels it says it has rendered."""
    decode = codecs.getincrementaldecoder("utf-8")("replace").decode
    buf = ""
    with stream:
        while chunk := stream.read1(65536):
            *lines, buf = re.split(r"[\r\n]", buf + decode(chunk))
            for line in lines:
                m = _PROGRESS.search(line)
                if m:
                    done[0] = int(m.group(1)) / max(int(m.group(2)), 1)
                elif line.strip():
                    tail.append(line.rstrip())
    if buf.strip():
        tail.append(buf.rstrip())
