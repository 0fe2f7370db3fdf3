"""How far each scanned object's convex hull stands off its scan: what a
finger touching the hull (Drake's stand-in for a mesh in point contact)
instead of the scan the camera renders would get wrong.

The YCB objects' collision geometry is their scan, rigid hydroelastic, so
the compliant fingertips and the table touch the scan
(``tests/test_touched_surface.py``); the `Ideal` world's point contact
still touches the hull. Per object: the distance from points sampled
evenly over the hull to the scan (median, 90th percentile, largest) and
the share of the hull farther than 2 mm from it.

Usage:
    python benchmarks/touched_surface.py [--objects A,B,...] [--json PATH]
"""

import argparse

import numpy as np
import trimesh

from fusion_systems.cli.arguments import check_json_path, object_names, report
from fusion_systems.objects import SIMULATED_OBJECT_NAMES, object_mesh

HULL_SAMPLES = 20_000
FAR_M = 2e-3


def hull_to_scan(name: str):
    """(points sampled over the object's convex hull, the hull's outward
    normals there, the scan's nearest points, their distances in m)."""
    mesh = object_mesh(name)
    hull = mesh.convex_hull
    points, faces = trimesh.sample.sample_surface(hull, HULL_SAMPLES, seed=0)
    nearest, distance, _ = trimesh.proximity.closest_point(mesh, points)
    return points, hull.face_normals[faces], nearest, distance


def hull_gap(name: str) -> dict:
    """One object's row (module doc); lengths in mm."""
    _, _, _, distance = hull_to_scan(name)
    return {"median_mm": round(1e3 * float(np.median(distance)), 2),
            "p90_mm": round(1e3 * float(np.percentile(distance, 90)), 2),
            "max_mm": round(1e3 * float(distance.max()), 2),
            "share_beyond_2mm": round(float(np.mean(distance > FAR_M)), 3)}


def run(names) -> dict:
    return {"objects": {name: hull_gap(name) for name in names}}


def table(result: dict) -> str:
    lines = ["| object | hull to scan, median | 90th percentile | largest | share of the hull > 2 mm off |",
             "|---|---|---|---|---|"]
    for name, row in result["objects"].items():
        lines.append(f"| {name} | {row['median_mm']:.2f} mm | {row['p90_mm']:.2f} mm "
                     f"| {row['max_mm']:.2f} mm | {100 * row['share_beyond_2mm']:.0f} % |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", default=",".join(SIMULATED_OBJECT_NAMES))
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    names = object_names(parser, args.objects, SIMULATED_OBJECT_NAMES, "simulated objects")
    check_json_path(parser, args.json)
    result = run(names)
    report(table(result), result, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
