"""``fusion-models``: acquire, list, show and remove object models.

Examples::

    fusion-models acquire can --object can --yaw 30
    fusion-models acquire box4 --object 003_cracker_box --views 4 --noise
    fusion-models acquire mug --rgb mug.png --depth mug.npy --camera cam.yaml
    fusion-models --db ~/models.sqlite list
    fusion-models show can --export-ply can.ply
    fusion-models remove can

The camera YAML of ``acquire --camera`` (metres, pixels; keys are checked)::

    width: 640
    height: 480
    fx: 589.4
    fy: 589.4
    cx: 319.5
    cy: 239.5
    depth_scale: 1.0          # metres per depth unit (0.001 for millimetres)
    X_WC:                     # camera optical frame (x right, y down,
      translation: [0.1, -0.2, 0.52]   # z forward) in a z-up frame W
      rotation: !Rpy { deg: [-140.76, 0.0, -77.01] }

Errors print one line, ``fusion-models: error: ...``, and exit with 1
(2 for a malformed command line).
"""

import argparse
import dataclasses
import math
import os
import sys
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform

from fusion_systems.model_store import ModelDatabase, ModelDatabaseError

PROG = "fusion-models"
DEFAULT_DB = "models.sqlite"
DB_ENVIRONMENT = "FUSION_MODELS_DB"


class CommandError(Exception):
    """A user error to report in one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        # One line instead of argparse's usage block.
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


@dataclasses.dataclass
class CameraFile:
    """The schema of ``acquire --camera`` (see the module doc).

    The module has no ``from __future__ import annotations``: Drake's
    ``yaml_load_typed`` needs these annotations as real types.
    """

    width: int = 0
    height: int = 0
    fx: float = 0.0
    fy: float = 0.0
    cx: float = 0.0
    cy: float = 0.0
    depth_scale: float = 1.0
    X_WC: Transform = dataclasses.field(default_factory=Transform)


def _load_camera(path: Path):
    from pydrake.common.yaml import yaml_load_typed

    from fusion_systems.vision.camera import CameraIntrinsics

    try:
        loaded = yaml_load_typed(schema=CameraFile, filename=str(path))
    except Exception as error:  # Any malformed YAML is the user's to fix.
        raise CommandError(f"camera file {path}: {error}") from None
    for field in ("width", "height", "fx", "fy"):
        if not getattr(loaded, field) > 0:
            raise CommandError(f"camera file {path}: {field} must be > 0")
    intrinsics = CameraIntrinsics(width=loaded.width, height=loaded.height,
                                  fx=loaded.fx, fy=loaded.fy, cx=loaded.cx,
                                  cy=loaded.cy)
    return intrinsics, loaded.X_WC.GetDeterministicValue(), loaded.depth_scale


def _read_user_view(args):
    import cv2

    if args.rgb is None and args.depth is None and args.camera is None:
        raise CommandError("acquire needs --object OBJ, or --rgb, --depth "
                           "and --camera")
    for flag in ("rgb", "depth", "camera"):
        if getattr(args, flag) is None:
            raise CommandError("acquire from files needs --rgb, --depth and "
                               f"--camera (missing --{flag})")
        if not Path(getattr(args, flag)).is_file():
            raise CommandError(f"--{flag}: no file {getattr(args, flag)}")
    intrinsics, X_WC, depth_scale = _load_camera(Path(args.camera))
    bgr = cv2.imread(str(args.rgb), cv2.IMREAD_COLOR)
    if bgr is None:
        raise CommandError(f"--rgb: {args.rgb} is not an image")
    if args.depth.suffix == ".npy":
        depth = np.load(args.depth, allow_pickle=False)
    else:
        depth = cv2.imread(str(args.depth), cv2.IMREAD_UNCHANGED)
        if depth is None:
            raise CommandError(f"--depth: {args.depth} is neither .npy nor "
                               "a readable (16-bit) image")
    depth = np.asarray(depth, float) * depth_scale
    metadata = {"input": {"rgb": str(args.rgb), "depth": str(args.depth),
                          "camera": str(args.camera)}}
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth, intrinsics, X_WC, \
        metadata


def _acquire_catalogue_object(args):
    from pydrake.math import RigidTransform, RollPitchYaw

    from fusion_systems.objects import OBJECT_NAMES
    from fusion_systems.vision.calibration import inject_calibration_error
    from fusion_systems.vision.camera import default_X_WC
    from fusion_systems.vision.config import DepthNoiseConfig
    from fusion_systems.vision.simulated_acquisition import (
        acquire_object, acquisition_camera_poses)

    if args.object not in OBJECT_NAMES:
        raise CommandError(f"--object: unknown object {args.object!r}; "
                           f"expected one of {', '.join(OBJECT_NAMES)}")
    if args.views < 1:
        raise CommandError(f"--views must be >= 1, got {args.views}")
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, math.radians(args.yaw)),
                          [args.x, args.y, 0.0])
    error_m, error_deg = args.calibration_error
    # The robot's belief of each camera pose: the truth off by the given
    # error (a random direction per view, seeded).
    X_WC_believed = [
        inject_calibration_error(X, error_m / 1000, math.radians(error_deg),
                                 seed=args.seed + k)
        for k, X in enumerate(acquisition_camera_poses(
            default_X_WC(), X_WB.translation(), args.views))]
    noise = (DepthNoiseConfig() if args.noise else DepthNoiseConfig(
        axial_sigma_coefficient=0.0, disparity_step=0.0,
        edge_dropout_probability=0.0))
    model, report = acquire_object(
        args.object, views=args.views, X_WC_believed=X_WC_believed, X_WB=X_WB,
        depth_noise=noise, model_name=args.name, seed=args.seed)
    source = {"object": args.object, "yaw_deg": args.yaw, "x_m": args.x,
              "y_m": args.y, "depth_noise": bool(args.noise),
              "calibration_error_mm_deg": [error_m, error_deg]}
    model.metadata["input"] = source
    return model, report


def _acquire_files(args):
    from fusion_systems.vision.acquisition import acquire_model

    rgb, depth, intrinsics, X_WC, metadata = _read_user_view(args)
    return acquire_model([(rgb, depth, intrinsics, X_WC)], name=args.name,
                         metadata=metadata)


def _acquire(args) -> str:
    from fusion_systems.vision.acquisition import AcquisitionError

    # Refuse a duplicate (or a bad database) before spending time on the
    # acquisition; the file itself is created only once there is a model.
    if args.db.exists():
        with ModelDatabase(args.db, flag="w") as db:
            if args.name in db and not args.replace:
                raise CommandError(f"a model named {args.name!r} is already "
                                   f"in {args.db} (use --replace)")
    try:
        if args.object is not None:
            if any(getattr(args, f) is not None for f in ("rgb", "depth",
                                                          "camera")):
                raise CommandError("give either --object or --rgb/--depth/"
                                   "--camera, not both")
            model, report = _acquire_catalogue_object(args)
        else:
            if args.views != 1:
                raise CommandError("--views needs --object (files give one "
                                   "view)")
            model, report = _acquire_files(args)
    except AcquisitionError as error:
        raise CommandError(f"acquisition failed: {error}") from None
    with ModelDatabase(args.db, flag="c") as db:
        db.add(model, replace=args.replace)
    e = report.extent_O * 1000
    return (f"acquired {model.name!r} from {len(report.views)} view(s): "
            f"{report.n_surface_points} points, {report.n_keypoints} "
            f"keypoints, extent {e[0]:.0f} x {e[1]:.0f} x {e[2]:.0f} mm -> "
            f"{args.db}")


def _list(args) -> str:
    with ModelDatabase(args.db) as db:
        rows = db.list()
    if not rows:
        return f"no models in {args.db}"
    width = max(4, *(len(r.name) for r in rows))
    lines = [f"{'name':<{width}}  {'points':>7}  {'keypoints':>9}  created"]
    lines += [f"{r.name:<{width}}  {r.n_points:>7}  {r.n_keypoints:>9}  "
              f"{r.created}" for r in rows]
    return "\n".join(lines)


def _show(args) -> str:
    with ModelDatabase(args.db) as db:
        model = db.get(args.name)
    low, high = model.points_O.min(axis=0), model.points_O.max(axis=0)
    e = (high - low) * 1000
    lines = [f"name:       {model.name}",
             f"created:    {model.created}",
             f"points:     {len(model.points_O)}",
             f"keypoints:  {len(model.keypoints_O)}",
             f"extent:     {e[0]:.1f} x {e[1]:.1f} x {e[2]:.1f} mm (in O)",
             f"colour:     {model.colour_view.shape[1]} x "
             f"{model.colour_view.shape[0]} px"]
    if "voxel_size_m" in model.metadata:
        lines.append(f"voxel:      {model.metadata['voxel_size_m'] * 1000:.1f}"
                     " mm")
    if "source" in model.metadata:
        lines.append(f"source:     {model.metadata['source']}")
    if "views" in model.metadata:
        lines.append(f"views:      {model.metadata['views']}")
    if model.sigmas_O is not None:
        seen = model.metadata.get("seen_fraction")
        lines.append("errors:     " + ("" if seen is None else
                                       f"{100 * seen:.0f} % seen by the camera, ")
                     + f"sigma {np.median(model.sigmas_O) * 1000:.2f} mm median, "
                     f"{model.sigmas_O.max() * 1000:.2f} mm max")
    if args.export_ply is not None:
        import open3d as o3d

        cloud = o3d.geometry.PointCloud(
            o3d.utility.Vector3dVector(model.points_O))
        cloud.normals = o3d.utility.Vector3dVector(model.normals_O)
        if not o3d.io.write_point_cloud(str(args.export_ply), cloud):
            raise CommandError(f"--export-ply: cannot write {args.export_ply}")
        lines.append(f"exported:   {args.export_ply}")
    return "\n".join(lines)


def _remove(args) -> str:
    with ModelDatabase(args.db, flag="w") as db:
        db.remove(args.name)
    return f"removed {args.name!r} from {args.db}"


def make_parser() -> argparse.ArgumentParser:
    default_db = os.environ.get(DB_ENVIRONMENT, DEFAULT_DB)
    parser = _Parser(
        prog=PROG, description="Object models for visual recognition: "
        "acquire one from one or more RGB-D views, list, show, remove.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("\n", 2)[2])
    parser.add_argument(
        "--db", type=Path, default=Path(default_db),
        help=f"the SQLite model database (default: ${DB_ENVIRONMENT} or "
        f"./{DEFAULT_DB}; created by 'acquire' only)")
    commands = parser.add_subparsers(dest="command", required=True,
                                     parser_class=_Parser)

    acquire = commands.add_parser(
        "acquire", help="acquire a model from one or more RGB-D views",
        description="Acquire a model from a simulated view of a catalogue "
        "object (--object) or from your own registered RGB-D view "
        "(--rgb, --depth, --camera).")
    acquire.add_argument("name", help="the new model's name")
    acquire.add_argument("--object", help="catalogue object to render on "
                         "the table")
    acquire.add_argument("--yaw", type=float, default=0.0,
                         help="object yaw on the table, degrees (default 0)")
    acquire.add_argument("--x", type=float, default=0.5,
                         help="object x in W, m (default 0.5)")
    acquire.add_argument("--y", type=float, default=0.0,
                         help="object y in W, m (default 0.0)")
    acquire.add_argument("--noise", action="store_true",
                         help="add Kinect-like depth noise to the render")
    acquire.add_argument("--seed", type=int, default=0,
                         help="depth-noise and calibration-error seed "
                         "(default 0)")
    acquire.add_argument("--views", type=int, default=1,
                         help="with --object: camera poses around the object"
                         ", registered into one model (default 1)")
    acquire.add_argument("--calibration-error", type=float, nargs=2,
                         default=[0.0, 0.0], metavar=("MM", "DEG"),
                         help="with --object: the error of the robot's "
                         "belief of each camera pose (default 0 0)")
    acquire.add_argument("--rgb", type=Path, help="colour image (PNG, ...)")
    acquire.add_argument("--depth", type=Path, help="depth image registered "
                         "to --rgb: .npy (float) or 16-bit PNG")
    acquire.add_argument("--camera", type=Path, help="camera YAML: "
                         "intrinsics, depth_scale and X_WC (see --help)")
    acquire.add_argument("--replace", action="store_true",
                         help="overwrite a model of the same name")
    acquire.set_defaults(run=_acquire)

    listing = commands.add_parser("list", help="list the stored models")
    listing.set_defaults(run=_list)

    show = commands.add_parser("show", help="details of one model")
    show.add_argument("name")
    show.add_argument("--export-ply", type=Path, metavar="FILE",
                      help="write the model's points and normals (in O) as "
                      "PLY")
    show.set_defaults(run=_show)

    remove = commands.add_parser("remove", help="delete one model")
    remove.add_argument("name")
    remove.set_defaults(run=_remove)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Runs the command line; returns the exit code."""
    args = make_parser().parse_args(argv)
    try:
        print(args.run(args))
    except (CommandError, ModelDatabaseError, ValueError, OSError) as error:
        message = " ".join(str(error).split())
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
