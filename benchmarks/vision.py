"""Vision benchmark: recognition and pose error under realistic conditions,
for the SIFT pipeline, its geometric peer and the two combined.

Each trial puts one catalogue object (the objects in turn) on the table and
renders it with Drake's RgbdSensor (``vision.scene``), the Kinect-like
depth noise (``vision.depth_noise``) always on; the conditions
(``vision.realistic_scenes`` draws their parts) are:

- ``upright``: the object standing upright, turned by a uniform yaw,
  anywhere on the table where the camera sees it whole (the reference for
  the others);
- ``lit_differently``: as ``upright`` under one or two directional lights
  in W (direction, intensity 0.5-1.3, warm or cool colour, shadows) unlike
  the acquisition's headlight; one of four light rigs per trial;
- ``noisy_colour``: as ``upright`` with the colour sensor's shot and read
  noise and blur (``vision.colour_noise``; magnitudes cited in
  ``config.ColourNoiseConfig``) in the test images and in the acquisition's;
- ``lying_down``: a stable resting pose other than upright (a can on its
  side, a box on another face), anywhere in view;
- ``cluttered``: upright, with 2-4 other catalogue objects at resting poses
  around it, about half between it and the camera;
- ``hand_occluded``: upright, with the hand-arm (``models/hand_arm``) at
  the side grasp's pre-grasp, the hand open, as the controller puts it
  (poses the arm cannot reach are drawn again);
- ``miscalibrated``: as ``upright``, with the camera pose the robot believes
  off by 2 cm / 2 deg (``calibration.inject_calibration_error`` of the
  checkerboard calibration): the models are acquired through it and
  recognition runs through it, trials of their own;
- ``all``: every resting pose, other lights, colour noise, clutter and the
  hand together, calibrated;
- ``all_multi_view``: ``all`` against models acquired from
  ``--acquisition-views`` views; ``upright_multi_view`` and
  ``lit_differently_multi_view``: those conditions against them (what a
  model of every side buys, with and without the other lights);
- ``lying_down_resting_poses`` and ``all_resting_poses``: those conditions
  against a database holding, per object, a model acquired from
  ``--acquisition-views`` views in each of its distinct resting poses
  (``simulated_acquisition.acquire_resting_poses``: an operator puts the
  object down on each side in turn), so that recognition has seen the
  faces an upright acquisition hides;
- ``all_oracle_reference_views``: ``all`` against reference views of the
  exact mesh (24 yaw views; an oracle: the robot has no exact mesh).

Every condition but the multi-view, resting-pose and oracle ones
recognises against the models acquired from one view
(``vision.simulated_acquisition``: the object alone, upright at
(0.5, 0, 0), through the believed camera pose,
with the depth noise and, in the conditions whose images have it, the
colour noise: one camera takes both) of every object of ``--objects``.

Methods, on the same images: ``sift`` (``recognition.recognise``), ``fpfh``
(``geometric_recognition.recognise_geometric``: FPFH + seeded RANSAC + ICP
on the depth cloud) and ``combined`` (SIFT, and FPFH when SIFT fails: its
time is SIFT's plus FPFH's then). ``--recognition`` and ``--acquisition``
take YAML overrides of ``RecognitionOptions`` and ``AcquisitionConfig``
(for example ``{equalise_brightness: true}`` in both: SIFT on
brightness-equalised images, ``features.equalise_brightness``; or
``{upsample_below: 200}`` in ``--acquisition``: the models' keypoints on
the enlarged crop, as recognition's); the reference views follow
``--recognition``'s ``equalise_brightness``. ``--target-only`` searches
each image for the target's models alone (its one model, or its models
of every resting pose), as the station does (its task names the object it
grasps), not the whole database: a result is then the target or wrong.
``--self-filter`` gives the robot's own pixels no depth before recognition
in the conditions with the hand, as the station's tracker does (see
``SelfFilter``; ``details``' ``self_filter`` scores its mask on the label
image).

Scoring (simulator truth, through the true camera pose for the decisions):
a result is *on* an object when the centre of the object's true mesh,
carried by the estimated pose, lies within 3 cm of where it is.
``recognition_rate``: the trials whose result names the target and is on
it. ``wrong_object_rate``: results naming an object they are not on (a
model that is not in the scene, or a pose off the named object); a result
that finds a distractor where it is counts as neither.  Errors over the
recognised trials: ``median_translation_error_mm`` of the body origin in W
through the believed camera pose; ``median_rotation_error_deg``
symmetry-aware for the plain can (the angle between the axes), the full
angle for the others. ``median_time_ms``: one call on this machine.

Also written: ``calibration_error_mm`` / ``_deg`` (checkerboard),
``acquisition_chamfer_mm`` (single-view models vs the true surface),
``multi_view_acquisition_chamfer_mm`` and
``resting_poses_acquisition_chamfer_mm`` (per model); under ``details`` per condition and
method the success rate, the share of results on a distractor, the
median error of the object's centre (blind to a symmetric shape's turn:
FPFH cannot tell a box's or a can's top from its bottom), the 90th
percentile error, stage times, failure statuses, per object, and the
median visible fraction of the target.

Usage:
    python benchmarks/vision.py [--trials N] [--seed S] [--objects A,B]
        [--conditions C1,C2] [--acquisition-views K] [--reference-views K]
        [--recognition YAML] [--acquisition YAML] [--target-only]
        [--self-filter] [--tiny]
        [--json PATH]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import yaml

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed  # noqa: E402
from pydrake.math import RigidTransform  # noqa: E402

from fusion_systems import hand  # noqa: E402
from fusion_systems.cli.arguments import check_json_path  # noqa: E402
from fusion_systems.contact_sensing.configs import (  # noqa: E402
    ARM_JOINT_ANGLE_NOISE_STD, JOINT_ANGLE_NOISE_STD, JOINT_OFFSET_ERROR_STD,
    LINK_POSITION_ERROR_STD, JointEncoderConfig, KinematicErrorConfig)
from fusion_systems.contact_sensing.joint_encoders import \
    measure_joint_state  # noqa: E402
from fusion_systems.grasping.kinematics import HandArmKinematics  # noqa: E402
from fusion_systems.metrics import transform_error  # noqa: E402
from fusion_systems.objects import (OBJECT_NAMES, object_mesh,  # noqa: E402
                                    object_surface_points)
from fusion_systems.vision import realistic_scenes  # noqa: E402
from fusion_systems.vision.acquisition import chamfer_distance_mm  # noqa: E402
from fusion_systems.vision.calibration import (calibrate_camera,  # noqa: E402
                                               inject_calibration_error)
from fusion_systems.vision.colour_noise import add_colour_noise  # noqa: E402
from fusion_systems.vision.config import (AcquisitionConfig,  # noqa: E402
                                          ColourNoiseConfig, RecognitionOptions)
from fusion_systems.vision.depth_noise import add_depth_noise  # noqa: E402
from fusion_systems.vision.geometric_recognition import \
    recognise_geometric  # noqa: E402
from fusion_systems.vision.recognition import recognise  # noqa: E402
from fusion_systems.vision.reference_model import build_reference_model  # noqa: E402
from fusion_systems.tracking.tracker import TrackerConfig, fit_table_plane  # noqa: E402
from fusion_systems.vision.scene import HAND_ARM_NAME, render_scene  # noqa: E402
from fusion_systems.vision.self_filter import (RobotSurface,  # noqa: E402
                                               SelfFilterConfig, robot_pixels)
from fusion_systems.vision.simulated_acquisition import (  # noqa: E402
    CARRIED_VIEW_ERROR, DEFAULT_X_WB_ACQUISITION, acquire_object,
    acquire_resting_poses, acquisition_camera_poses)


@dataclasses.dataclass(frozen=True)
class Condition:
    """What a condition's trials hold."""

    resting: str = "upright"  # "upright", "lying" or "any"
    lights: bool = False
    colour_noise: bool = False
    clutter: bool = False
    hand: bool = False
    miscalibrated: bool = False
    # "acquired", "multi_view", "resting_poses", "reference_views"
    models: str = "acquired"


_ALL = dict(resting="any", lights=True, colour_noise=True, clutter=True, hand=True)
CONDITIONS = {
    "upright": Condition(),
    "lit_differently": Condition(lights=True),
    "noisy_colour": Condition(colour_noise=True),
    "lying_down": Condition(resting="lying"),
    "cluttered": Condition(clutter=True),
    "hand_occluded": Condition(hand=True),
    "miscalibrated": Condition(miscalibrated=True),
    "all": Condition(**_ALL),
    "all_multi_view": Condition(**_ALL, models="multi_view"),
    "all_oracle_reference_views": Condition(**_ALL, models="reference_views"),
    # Last, so that the conditions before draw as they did without them.
    "upright_multi_view": Condition(models="multi_view"),
    "lit_differently_multi_view": Condition(lights=True, models="multi_view"),
    "lying_down_resting_poses": Condition(resting="lying", models="resting_poses"),
    "all_resting_poses": Condition(**_ALL, models="resting_poses"),
}
METHODS = ("sift", "fpfh", "combined")
SYMMETRIC = {"can"}
MISCALIBRATION = (0.02, np.radians(2.0))
# A pose is on an object when it carries the object's centre within this.
ON_OBJECT_M = 0.03
LIGHT_RIGS = 4
# Objects not in a trial wait behind the camera (one renderer serves all).
_PARKED = RigidTransform([-5.0, -5.0, -5.0])


def acquired_models(names, views: int, X_WC_true, X_WC_believed, seed: int,
                    colour_noise, config: AcquisitionConfig | None = None,
                    resting: bool = False) -> dict:
    """Model name -> model: per object, its model acquired at (0.5, 0, 0)
    from ``views`` views (``vision.simulated_acquisition``), or with
    ``resting`` one per distinct resting pose there; the first view's
    camera pose is the believed one, the others' the truth off by
    ``CARRIED_VIEW_ERROR`` (the arm's kinematics); ``config``: the
    acquisition's options."""
    true = acquisition_camera_poses(X_WC_true, DEFAULT_X_WB_ACQUISITION.translation(),
                                    views)
    believed = [X_WC_believed] + [
        inject_calibration_error(X, *CARRIED_VIEW_ERROR, seed=seed + k)
        for k, X in enumerate(true[1:], start=1)]
    common = dict(views=views, X_WC_believed=believed, colour_noise=colour_noise,
                  config=config, seed=seed)
    if resting:
        return {model.name: model for name in names
                for model, _ in acquire_resting_poses(name, **common)}
    return {name: acquire_object(name, **common)[0] for name in names}


def chamfer_to_truth(name: str, model) -> float:
    """Scoring only: the model's Chamfer distance to the true surface."""
    X_BO = RigidTransform(np.array(model.metadata["X_BO"]))
    truth_B = object_surface_points(name, n=20000)[0]
    return float(chamfer_distance_mm(X_BO.multiply(model.points_O.T).T, truth_B))


def model_key(condition: Condition) -> tuple:
    """Which models a condition recognises against: (source,
    miscalibrated, acquired with colour noise). The camera that takes the
    test images acquired the models: with colour noise in one, in both;
    the oracle's reference views are noiseless renders."""
    noisy = condition.colour_noise and condition.models != "reference_views"
    return condition.models, condition.miscalibrated, noisy


def centre_B(name: str) -> np.ndarray:
    lower, upper = object_mesh(name).bounds
    return 0.5 * (lower + upper)


def draw_scene(name: str, condition: Condition, rng, camera, candidates):
    """(target pose, distractors, hand angles or None) of one trial."""
    poses = realistic_scenes.resting_poses(name)
    for _ in range(50):
        if condition.resting == "upright" or len(poses) == 1:
            R = poses[0]
        elif condition.resting == "lying":
            R = poses[1 + int(rng.integers(len(poses) - 1))]
        else:
            R = poses[int(rng.integers(len(poses)))]
        X_WO = realistic_scenes.pose_in_view(name, R, X_WC=camera.true,
                                        intrinsics=camera.intrinsics, rng=rng)
        q = realistic_scenes.pre_grasp_q(name, X_WO) if condition.hand else None
        if not condition.hand or q is not None:
            break
    else:
        raise RuntimeError(f"no reachable pre-grasp for {name!r} in 50 draws")
    others = (realistic_scenes.distractors(name, X_WO, candidates,
                                      p_WCamera=camera.true.translation(), rng=rng)
              if condition.clutter else [])
    return X_WO, others, q


def render(scene, candidates, *, renderer_params=None, hand_q=None):
    poses = dict(scene)
    return render_scene([(n, poses.get(n, _PARKED)) for n in candidates],
                        renderer_params=renderer_params, hand_q=hand_q)


class SelfFilter:
    """``--self-filter``: the robot's pixels, found as the tracker finds
    them (``vision.self_filter``: the hand-arm's visual model at the
    encoders' angles through the robot's own kinematic model, with the
    realistic errors of ``contact_sensing.configs``, seen through the
    believed camera pose and registered on the depth at the finest
    threshold only: the camera is calibrated, so the robot is where its
    model puts it but for that model's millimetres, and a coarse
    registration pairs it with the objects around it), are given no depth
    before recognition, so that neither recogniser takes the hand for part
    of the object."""

    def __init__(self, seed: int):
        self.kinematics = HandArmKinematics(kinematic_error=KinematicErrorConfig(
            link_position_error_std=LINK_POSITION_ERROR_STD,
            joint_offset_error_std=JOINT_OFFSET_ERROR_STD, seed=seed))
        self.config = SelfFilterConfig()
        k = self.kinematics
        self.surface = RobotSurface.of(k.plant, k.scene_graph, k.model,
                                       spacing=self.config.spacing, seed=seed)
        self.encoders = JointEncoderConfig(position_noise_std=JOINT_ANGLE_NOISE_STD,
                                           arm_position_noise_std=ARM_JOINT_ANGLE_NOISE_STD)

    def __call__(self, depth, intrinsics, X_WC, q, rng) -> np.ndarray:
        """(H, W) bool: the robot's pixels, with the hand-arm at the true
        angles ``q`` as its encoders read them."""
        k = self.kinematics
        n = len(q)
        q_measured = measure_joint_state(np.concatenate([q, np.zeros(n)]), self.encoders,
                                         n, rng, num_arm_positions=len(hand.ARM_JOINTS))[:n]
        k.plant.SetPositions(k.context, q_measured)
        p_WR, n_WR = self.surface.in_world(k.plant, k.context)
        plane = fit_table_plane(depth, intrinsics,
                                threshold=TrackerConfig().plane_threshold)
        mask, _, _ = robot_pixels(depth, intrinsics, X_WC, p_WR, n_WR,
                                  (slice(0, intrinsics.height), slice(0, intrinsics.width)),
                                  T_init=np.eye(4), table_plane_C=plane,
                                  config=self.config)
        return mask


def robot_share(robot: np.ndarray, view, name: str, depth: np.ndarray) -> dict:
    """What the self-filter's mask took, scored on the label image: the
    share of the hand-arm's pixels with a depth return (the others, the
    arm nearer than the camera's range, are no point to any recogniser)
    it found, and of the target's it took."""
    returned = np.isfinite(depth) & (depth > 0)
    truth, target = view.mask_of(HAND_ARM_NAME) & returned, view.mask_of(name)
    return {"robot_found": float((robot & truth).sum() / max(truth.sum(), 1)),
            "target_taken": float((robot & target).sum() / max(target.sum(), 1))}


def score(name, result, time_ms, scene, database, X_WC_true, X_WC_believed):
    """One method's row for one trial (see the module doc); ``database``:
    model name -> (object, true X_BO)."""
    row = {"object": name, "success": result.success, "status": result.status,
           "time_ms": time_ms, "recognised": False, "wrong_object": False,
           "on_distractor": False, "translation_mm": np.nan, "rotation_deg": np.nan,
           "centre_mm": np.nan,
           "stage_ms": {k: 1e3 * v for k, v in result.times_s.items()}}
    if not result.success:
        return row
    named, X_BO = database[result.model_name]
    X_CB = result.X_CO @ X_BO.inverse()
    truth = dict(scene)
    on = named in truth and np.linalg.norm(
        X_WC_true @ X_CB @ centre_B(named) - truth[named] @ centre_B(named)) < ON_OBJECT_M
    row["recognised"] = bool(on and named == name)
    row["wrong_object"] = bool(not on)
    row["on_distractor"] = bool(on and named != name)
    if row["recognised"]:
        X_WB = X_WC_believed @ X_CB
        dp, angle = transform_error(X_WB, truth[name])
        if name in SYMMETRIC:
            cos = X_WB.rotation().col(2) @ truth[name].rotation().col(2)
            angle = float(np.arccos(np.clip(cos, -1.0, 1.0)))
        centre = np.linalg.norm(X_WB @ centre_B(name) - truth[name] @ centre_B(name))
        row.update(translation_mm=1e3 * dp, rotation_deg=float(np.degrees(angle)),
                   centre_mm=1e3 * float(centre))
    return row


def combined(sift, fpfh):
    """The combined method's result and time from the two runs."""
    (r1, t1), (r2, t2) = sift, fpfh
    return (r1, t1) if r1.success else (r2, t1 + t2)


def summarise(rows: list[dict]) -> dict:
    """The issue's per-method numbers."""
    def median(key):
        values = [r[key] for r in rows if r["recognised"]]
        return float(np.median(values)) if values else float("nan")
    return {
        "recognition_rate": float(np.mean([r["recognised"] for r in rows])),
        "wrong_object_rate": float(np.mean([r["wrong_object"] for r in rows])),
        "median_translation_error_mm": median("translation_mm"),
        "median_rotation_error_deg": median("rotation_deg"),
        "median_time_ms": float(np.median([r["time_ms"] for r in rows])),
    }


def details(rows: list[dict]) -> dict:
    recognised = [r["translation_mm"] for r in rows if r["recognised"]]
    centre = [r["centre_mm"] for r in rows if r["recognised"]]
    return {
        "median_centre_error_mm": float(np.median(centre)) if centre else float("nan"),
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "on_distractor_rate": float(np.mean([r["on_distractor"] for r in rows])),
        "p90_translation_error_mm": (float(np.percentile(recognised, 90))
                                     if recognised else float("nan")),
        "median_stage_ms": {
            stage: float(np.median([r["stage_ms"][stage] for r in rows
                                    if stage in r["stage_ms"]]))
            for stage in dict.fromkeys(k for r in rows for k in r["stage_ms"])},
        "statuses": {s: sum(r["status"] == s for r in rows)
                     for s in sorted({r["status"] for r in rows})},
    }


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trials", type=int, default=10,
                        help="trials per condition (the objects in turn)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--objects", default=",".join(OBJECT_NAMES),
                        help="the objects recognised (the database); "
                        "distractors come from the whole catalogue")
    parser.add_argument("--conditions", default=",".join(CONDITIONS))
    parser.add_argument("--acquisition-views", type=int, default=4)
    parser.add_argument("--self-filter", action="store_true",
                        help="remove the robot's pixels (found by the robot "
                        "self-filter) from the depth before recognition")
    parser.add_argument("--reference-views", type=int, default=24,
                        help="views of the oracle's reference models")
    parser.add_argument("--recognition", default="{}",
                        help="YAML overrides of RecognitionOptions (its seed "
                        "is --seed)")
    parser.add_argument("--acquisition", default="{}",
                        help="YAML overrides of the models' AcquisitionConfig")
    parser.add_argument("--target-only", action="store_true",
                        help="search each image for the target's model only "
                        "(the station's task names its object) instead of "
                        "the whole database")
    parser.add_argument("--tiny", action="store_true",
                        help="1 trial per condition, the can only, 2 "
                        "acquisition and 4 reference views, for tests")
    parser.add_argument("--json", type=Path, help="write the results here")
    args = parser.parse_args(argv)
    check_json_path(parser, args.json)
    names = args.objects.split(",")
    if args.tiny:
        names, args.trials = ["can"], 1
        args.acquisition_views, args.reference_views = 2, 4
    for name in names:
        if name not in OBJECT_NAMES:
            parser.error(f"--objects: unknown object {name!r}; known: {OBJECT_NAMES}")
    conditions = args.conditions.split(",")
    for c in conditions:
        if c not in CONDITIONS:
            parser.error(f"--conditions: unknown condition {c!r}; known: {list(CONDITIONS)}")
    try:
        options = dataclasses.replace(yaml_load_typed(
            schema=RecognitionOptions, data=args.recognition), seed=args.seed)
        acquisition = yaml_load_typed(schema=AcquisitionConfig, data=args.acquisition)
    except (RuntimeError, ValueError) as error:
        parser.error(f"--recognition / --acquisition: {error}")
    if acquisition.equalise_brightness != options.equalise_brightness:
        parser.error("--acquisition's equalise_brightness must equal "
                     "--recognition's: recognition matches the models' features")
    colour_noise = ColourNoiseConfig()

    board_view = render_scene([])
    board_depth = add_depth_noise(board_view.depth,
                                  focal_length=board_view.intrinsics.fx, rng=args.seed)
    calibration = calibrate_camera(board_view.rgb, board_depth, board_view.intrinsics,
                                   X_WC_true=board_view.X_WC)
    camera = argparse.Namespace(true=board_view.X_WC, intrinsics=board_view.intrinsics,
                                believed={False: calibration.X_WC,
                                          True: inject_calibration_error(
                                              calibration.X_WC, *MISCALIBRATION,
                                              seed=args.seed)})

    start = time.perf_counter()
    needed = {model_key(CONDITIONS[c]) for c in conditions}
    needed.add(("acquired", False, False))
    models = {}
    for source, miscalibrated, noisy in sorted(needed):
        if source == "reference_views":
            models[source, miscalibrated, noisy] = {
                n: build_reference_model(n, n_views=args.reference_views,
                                         equalise_brightness=options.equalise_brightness)
                for n in names}
        else:
            views = 1 if source == "acquired" else args.acquisition_views
            models[source, miscalibrated, noisy] = acquired_models(
                names, views, camera.true, camera.believed[miscalibrated],
                args.seed, colour_noise if noisy else None, acquisition,
                resting=source == "resting_poses")
    built = ", ".join(s + (" miscalibrated" if m else "") + (" noisy colour" if n else "")
                      for s, m, n in models)
    print(f"models: {time.perf_counter() - start:.1f} s: {built}")
    rigs = realistic_scenes.light_rigs(LIGHT_RIGS, seed=args.seed)
    self_filter = SelfFilter(args.seed) if args.self_filter else None
    robot_found = {c: [] for c in conditions}
    candidates = list(OBJECT_NAMES)

    rows = {c: {m: [] for m in METHODS} for c in conditions}
    visible = {c: [] for c in conditions}
    for ci, c in enumerate(conditions):
        condition = CONDITIONS[c]
        database = models[model_key(condition)]
        truth_of = {n: (m.metadata["object"], RigidTransform(np.array(m.metadata["X_BO"])))
                    for n, m in database.items()}
        X_WC = camera.believed[condition.miscalibrated]
        for trial in range(args.trials):
            rng = np.random.default_rng([args.seed, list(CONDITIONS).index(c), trial])
            name = names[trial % len(names)]
            X_WO, others, q = draw_scene(name, condition, rng, camera, candidates)
            scene = [(name, X_WO)] + others
            view = render(scene, candidates,
                          renderer_params=(rigs[trial % LIGHT_RIGS] if condition.lights
                                           else None), hand_q=q)
            if others or q is not None:
                alone = render([(name, X_WO)], candidates)
                visible[c].append(float(view.mask_of(name).sum()
                                        / max(alone.mask_of(name).sum(), 1)))
            rgb = (add_colour_noise(view.rgb, config=colour_noise, rng=rng)
                   if condition.colour_noise else view.rgb)
            depth = add_depth_noise(view.depth, focal_length=view.intrinsics.fx, rng=rng)
            if self_filter is not None and q is not None:
                # Its own stream: the trial draws as it does without it.
                encoders = np.random.default_rng(
                    [args.seed, list(CONDITIONS).index(c), trial, 1])
                robot = self_filter(depth, view.intrinsics, X_WC, q, encoders)
                robot_found[c].append(robot_share(robot, view, name, depth))
                depth = np.where(robot, 0.0, depth)
            runs = {}
            for method, recogniser in (("sift", recognise), ("fpfh", recognise_geometric)):
                t = time.perf_counter()
                models_searched = [m for m in database.values()
                                   if not args.target_only
                                   or m.metadata["object"] == name]
                result = recogniser(rgb, depth, view.intrinsics, models_searched,
                                    X_WC=X_WC, options=options)
                runs[method] = (result, 1e3 * (time.perf_counter() - t))
            runs["combined"] = combined(runs["sift"], runs["fpfh"])
            for method, (result, time_ms) in runs.items():
                rows[c][method].append(score(name, result, time_ms, scene, truth_of,
                                             camera.true, X_WC))
        print(f"{c}: done ({args.trials} trials)", flush=True)

    summary = {
        "conditions": {c: {"trials": args.trials,
                           "methods": {m: summarise(rows[c][m]) for m in METHODS}}
                       for c in conditions},
        "calibration_error_mm": 1e3 * calibration.translation_error_m,
        "calibration_error_deg": float(np.degrees(calibration.rotation_error_rad)),
        "acquisition_chamfer_mm": {n: chamfer_to_truth(n, m)
                                   for n, m in models["acquired", False, False].items()},
    }
    multi_view = [k for k in models if k[0] == "multi_view"]
    if multi_view:
        summary["multi_view_acquisition_chamfer_mm"] = {
            n: chamfer_to_truth(n, m) for n, m in models[multi_view[0]].items()}
    resting = [k for k in models if k[0] == "resting_poses"]
    if resting:
        summary["resting_poses_acquisition_chamfer_mm"] = {
            n: chamfer_to_truth(m.metadata["object"], m)
            for n, m in models[resting[0]].items()}
    summary["details"] = {
        c: {"methods": {m: details(rows[c][m]) for m in METHODS},
            "per_object": {m: {n: summarise([r for r in rows[c][m] if r["object"] == n])
                               for n in names} for m in METHODS},
            "median_visible_fraction": (float(np.median(visible[c])) if visible[c]
                                        else 1.0),
            **({"self_filter": {k: float(np.median([f[k] for f in robot_found[c]]))
                                for k in ("robot_found", "target_taken")}}
               if robot_found[c] else {})}
        for c in conditions}
    summary.update({
        "objects": names, "seed": args.seed, "acquisition_views": args.acquisition_views,
        "reference_views": args.reference_views,
        "recognition_options": yaml.safe_load(yaml_dump_typed(options)),
        "acquisition_options": yaml.safe_load(yaml_dump_typed(acquisition)),
        "target_only": args.target_only,
        "self_filter": args.self_filter,
        "injected_calibration_error": {"translation_mm": 1e3 * MISCALIBRATION[0],
                                       "rotation_deg": float(np.degrees(MISCALIBRATION[1]))},
        "oracle": {"all_oracle_reference_views": "reference views of the exact mesh"},
    })

    print(f"calibration error: {summary['calibration_error_mm']:.2f} mm, "
          f"{summary['calibration_error_deg']:.3f} deg")
    print(f"{'condition':28s} {'method':9s} {'trials':>6s} {'recog':>6s} {'wrong':>6s} "
          f"{'t_mm':>7s} {'r_deg':>7s} {'ms':>7s} {'visible':>7s}")
    for c, s in summary["conditions"].items():
        for m, v in s["methods"].items():
            print(f"{c:28s} {m:9s} {s['trials']:6d} {v['recognition_rate']:6.2f} "
                  f"{v['wrong_object_rate']:6.2f} {v['median_translation_error_mm']:7.2f} "
                  f"{v['median_rotation_error_deg']:7.2f} {v['median_time_ms']:7.1f} "
                  f"{summary['details'][c]['median_visible_fraction']:7.2f}")
    print("acquisition Chamfer, 1 view (mm):",
          {k: round(v, 2) for k, v in summary["acquisition_chamfer_mm"].items()})
    if "multi_view_acquisition_chamfer_mm" in summary:
        print(f"acquisition Chamfer, {args.acquisition_views} views (mm):",
              {k: round(v, 2) for k, v in
               summary["multi_view_acquisition_chamfer_mm"].items()})
    if "resting_poses_acquisition_chamfer_mm" in summary:
        values = list(summary["resting_poses_acquisition_chamfer_mm"].values())
        print(f"acquisition Chamfer, every resting pose ({len(values)} models): "
              f"median {np.median(values):.2f} mm, max {max(values):.2f} mm")
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
