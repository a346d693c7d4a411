"""Grow one CCO tree with svVascularize (run with bench/.svv-venv/bin/python, see svv_suite.sh).

    bench/.svv-venv/bin/python bench/svv_grow.py TISSUE.npz N_END SEED OUT.csv

TISSUE.npz holds ``labels`` (0/1/2), ``affine`` (voxel index -> world mm) and ``root_mm``, as
``savo bench --quality --suite --export-svv-inputs`` writes them. The tissue's surface
(marching cubes of the tissue mask at 0.5, in index space, mapped to world mm by the
affine, Taubin-smoothed) is svv's domain; the tree is svv's classic CCO (``Tree.n_add``,
Murray exponent 3, svv's defaults otherwise) from the root, with ``N_END`` terminals.

Writes OUT.csv in the columns of a run directory's tree.csv (node, parent, x_mm, y_mm, z_mm,
radius_mm, flow_ml_per_min, n_terminals): svv's topology and node positions, svv's radii,
no flow (the scorer recomputes radii and flows with the paper's law), and OUT.json with
svv's version and the seconds it took (domain, tree).
"""

from __future__ import annotations

import json
import sys
import time
from importlib.metadata import version

import numpy as np
import pyvista as pv


def surface(labels: np.ndarray, affine: np.ndarray) -> pv.PolyData:
    mask = np.pad((labels > 0).astype(np.float32), 1)
    img = pv.ImageData(dimensions=mask.shape, spacing=(1, 1, 1), origin=(-1, -1, -1))
    img.point_data["m"] = mask.ravel(order="F")
    surf = img.contour([0.5], scalars="m").triangulate().clean()
    surf = surf.transform(affine, inplace=False)
    surf = surf.smooth_taubin(n_iter=30, pass_band=0.1)
    if surf.n_points > 6000:  # svv's domain fit grows with the points: keep it moderate
        surf = surf.decimate(1.0 - 6000 / surf.n_points)
    return surf.compute_normals(auto_orient_normals=True)


def main(argv) -> int:
    src, n_end, seed, out = argv[0], int(argv[1]), int(argv[2]), argv[3]
    from svv.domain.domain import Domain
    from svv.tree.tree import Tree

    z = np.load(src)
    t0 = time.perf_counter()
    dom = Domain(surface(z["labels"], z["affine"]))
    dom.set_random_seed(seed)
    dom.create()
    dom.solve()
    dom.build()
    t1 = time.perf_counter()
    tree = Tree()
    tree.set_domain(dom)
    tree.set_root(np.asarray(z["root_mm"], float))
    tree.n_add(n_end - 1)
    t2 = time.perf_counter()
    data = np.asarray(tree.data)
    prox, dist = data[:, 0:3], data[:, 3:6]
    parent_seg = data[:, 17]
    radius = data[:, 21]
    n = data.shape[0]
    # nodes: 0 the root's proximal point, then segment s's distal point as node s + 1
    par = np.where(np.isnan(parent_seg), 0, np.nan_to_num(parent_seg, nan=-1) + 1).astype(int)
    xyz = np.vstack([prox[np.isnan(parent_seg)][:1], dist])
    rad = np.concatenate([[radius[np.isnan(parent_seg)][0]], radius])
    parent = np.concatenate([[-1], par])
    kids = np.bincount(parent[1:], minlength=n + 1)
    nterm = (kids == 0).astype(int)
    nterm[0] = 0
    for v in _bottom_up(parent):
        nterm[parent[v]] += nterm[v]
    lines = ["node,parent,x_mm,y_mm,z_mm,radius_mm,flow_ml_per_min,n_terminals"]
    for v in range(n + 1):
        x, y, zz = xyz[v]
        lines.append(f"{v},{parent[v]},{x:.17g},{y:.17g},{zz:.17g},{rad[v]:.17g},,{nterm[v]}")
    with open(out, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    meta = {
        "svv": version("svv"),
        "svv_accelerated": version("svv-accelerated"),
        "n_end": n_end,
        "terminals": int((kids[1:] == 0).sum()),
        "seed": seed,
        "domain_s": t1 - t0,
        "tree_s": t2 - t1,
        "surface_points": int(dom.points.shape[0]),
        "root_mm": [float(v) for v in z["root_mm"]],
    }
    with open(out.rsplit(".", 1)[0] + ".json", "w") as fh:
        json.dump(meta, fh, indent=1)
    print(json.dumps(meta))
    return 0


def _bottom_up(parent: np.ndarray) -> list[int]:
    """Every node but the root, children before their parents (svv's segment numbering is not
    topological: a split segment's new upstream part is appended after its children)."""
    kids = [[] for _ in parent]
    for v in range(1, parent.size):
        kids[parent[v]].append(v)
    order, stack = [], [0]
    while stack:
        u = stack.pop()
        order.append(u)
        stack.extend(kids[u])
    return [v for v in reversed(order) if v != 0]


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
