"""VisionTracker: follows the object in the depth images between
recognitions (``tracking.tracker.track_object``)."""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F

from fusion_systems.pose_fitting.symmetry import revolution_twist
from fusion_systems.tracking.tracker import (TrackResult, TrackerConfig,
                                             TrackingModel, fit_table_plane,
                                             prediction_window, track_object,
                                             with_recognition_turn)
from fusion_systems.vision.camera import CameraIntrinsics
from fusion_systems.vision.config import DepthNoiseConfig
from fusion_systems.vision.depth_noise import add_depth_noise
from fusion_systems.vision.recognition import RecognitionResult
from fusion_systems.vision.self_filter import (RobotSurface, SelfFilterConfig,
                                               robot_pixels)

__all__ = ["VisionTracker", "VisionTrackerState"]

NOTHING_TO_TRACK = "nothing to track from yet"


@dataclasses.dataclass(frozen=True)
class VisionTrackerState:
    """The tracker's state: the last frame's outcome (``valid``,
    ``status``, ``stamp`` its time, ``recognised`` whether it tracked from a
    new recognition), the last tracked pose and its
    registration covariance (held while lost), the frames processed, the
    table's plane and the self-filter's registration of the robot (the
    robot as seen = ``T_robot_C`` times the robot as believed, in C)."""

    valid: bool = False
    recognised: bool = False
    status: str = NOTHING_TO_TRACK
    X_WO: RigidTransform | None = None
    covariance: np.ndarray | None = None
    stamp: float = -1.0
    frames: int = 0
    table_plane_C: tuple | None = None
    T_robot_C: np.ndarray | None = None


class VisionTracker(LeafSystem):
    """Tracks the object by ICP on every camera frame, from a new
    recognition when there is one, else from the prediction (the fused
    estimate) when connected, else from its own last pose.

    .. pydrake_system::

        name: VisionTracker
        input_ports:
        - depth_image
        - measured_state (optional)
        - recognition
        - X_WO_prediction (optional)
        - prediction_valid (optional)
        output_ports:
        - X_WO
        - covariance
        - valid
        - status
        - stamp
        - recognised

    ``depth_image`` (ImageDepth32F) is the camera's, noised here with the
    scenario's depth noise; ``measured_state`` is the hand-arm's measured
    [q; v], from which the robot's own pixels are found and left out
    (``vision.self_filter``: its visual model placed by ``kinematics``,
    registered on the depth); the table's plane is found in the first frame with
    depth and kept (the camera and the table stay put); ``recognition`` is
    the vision estimator's ``result``
    (a RecognitionResult: a new successful one re-initialises the track;
    with ``config.keep_recognition_turn`` that track keeps the
    recognition's turn about the model's axis of revolution and its
    variance, ``tracking.tracker.with_recognition_turn``).
    Outputs, from state: ``X_WO`` (abstract RigidTransform, the last tracked
    pose), ``covariance`` (abstract 6 x 6, its registration error [w; v] in
    O without the calibration's; inf before the first), ``valid`` (1, 1.0
    when this frame tracked), ``status`` (abstract str), ``stamp`` (1, the
    time of the frame), ``recognised`` (1, 1.0 when this frame tracked from
    a new recognition: a pose found without the prediction, so that a
    filter fed the prediction's tracks can tell them apart).
    """

    def __init__(self, *, model_points_O, model_normals_O,
                 intrinsics: CameraIntrinsics, X_WC: RigidTransform,
                 period: float, kinematics=None,
                 self_filter: SelfFilterConfig | None = None,
                 config: TrackerConfig | None = None,
                 depth_noise: DepthNoiseConfig | None = None, seed: int = 0):
        super().__init__()
        if not period > 0:
            raise ValueError(f"period must be positive, got {period}")
        self._model = TrackingModel.of(model_points_O, model_normals_O)
        self._intrinsics = intrinsics
        self._X_WC = X_WC
        self._kinematics = kinematics
        self._self_filter = (SelfFilterConfig() if self_filter is None
                             else self_filter)
        if kinematics is not None:
            self._robot = RobotSurface.of(
                kinematics.plant, kinematics.scene_graph, kinematics.model,
                spacing=self._self_filter.spacing, seed=seed)
            self._robot_context = kinematics.CreateModelContext()
        self._config = TrackerConfig() if config is None else config
        self._revolution = (revolution_twist(self._model.points_O)
                            if self._config.keep_recognition_turn else None)
        self._noise = depth_noise
        self._seed = int(seed)
        self._depth_in = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F()))
        self._state_in = self.DeclareVectorInputPort(
            "measured_state", 2 * (kinematics.plant.num_positions()
                                   if kinematics is not None else 0))
        self._recognition_in = self.DeclareAbstractInputPort(
            "recognition", AbstractValue.Make(RecognitionResult(status="")))
        self._prediction_in = self.DeclareAbstractInputPort(
            "X_WO_prediction", AbstractValue.Make(RigidTransform()))
        self._prediction_valid_in = self.DeclareVectorInputPort(
            "prediction_valid", 1)
        self._state = self.DeclareAbstractState(
            AbstractValue.Make(VisionTrackerState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)
        ticket = {self.abstract_state_ticket(self._state)}

        def output(name, model, value_of):
            return self.DeclareAbstractOutputPort(
                name, lambda: AbstractValue.Make(model),
                lambda context, value: value.set_value(
                    value_of(self.tracker_state(context))),
                prerequisites_of_calc=ticket)

        self._X_WO_out = output("X_WO", RigidTransform(),
                                lambda s: s.X_WO or RigidTransform())
        self._covariance_out = output(
            "covariance", np.eye(6), lambda s: np.diag(np.full(6, np.inf))
            if s.covariance is None else s.covariance)
        self._status_out = output("status", "", lambda s: s.status)
        self._valid_out = self.DeclareVectorOutputPort(
            "valid", 1, lambda context, out: out.SetAtIndex(
                0, float(self.tracker_state(context).valid)),
            prerequisites_of_calc=ticket)
        self._stamp_out = self.DeclareVectorOutputPort(
            "stamp", 1, lambda context, out: out.SetAtIndex(
                0, self.tracker_state(context).stamp),
            prerequisites_of_calc=ticket)
        self._recognised_out = self.DeclareVectorOutputPort(
            "recognised", 1, lambda context, out: out.SetAtIndex(
                0, float(self.tracker_state(context).recognised)),
            prerequisites_of_calc=ticket)

    def tracker_state(self, context) -> VisionTrackerState:
        return context.get_abstract_state(self._state).get_value()

    def _start(self, context, previous: VisionTrackerState):
        """Where to track from: a new recognition, else the prediction,
        else the last tracked pose."""
        recognition = self._recognition_in.Eval(context)
        if recognition.success:
            return recognition.X_WO, "from recognition"
        if (self._prediction_in.HasValue(context)
                and self._prediction_valid_in.HasValue(context)
                and self._prediction_valid_in.Eval(context)[0] > 0.5):
            return self._prediction_in.Eval(context), "from the fused estimate"
        if previous.X_WO is not None:
            return previous.X_WO, "from the last track"
        return None, ""

    def _with_recognition_turn(self, context, result: TrackResult) -> TrackResult:
        """The track from a recognition with the recognition's turn
        (``keep_recognition_turn``); lost when the recognition gives no
        variance of that turn."""
        recognition = self._recognition_in.Eval(context)
        try:
            return with_recognition_turn(result, recognition.X_WO,
                                         recognition.covariance_O,
                                         self._revolution)
        except ValueError as error:
            return TrackResult(False, f"lost: the recognition's turn ({error})")

    def _robot_pixels(self, context, depth, window, plane, T_robot):
        """The robot's pixels in the tracker's ``window`` and the
        self-filter's registration, refined from ``T_robot``; (None,
        ``T_robot``) without the kinematics or the measured state."""
        if self._kinematics is None or not self._state_in.HasValue(context):
            return None, T_robot
        plant = self._kinematics.plant
        q = self._state_in.Eval(context)[:plant.num_positions()]
        plant.SetPositions(self._robot_context, q)
        p_WR, n_WR = self._robot.in_world(plant, self._robot_context)
        mask, T, _ = robot_pixels(
            depth, self._intrinsics, self._X_WC, p_WR, n_WR, window,
            T_init=T_robot, table_plane_C=plane,
            config=self._self_filter)
        return mask, T

    def _update(self, context, state) -> None:
        previous = self.tracker_state(context)
        t = context.get_time()
        frames = previous.frames
        plane = previous.table_plane_C
        T_robot = previous.T_robot_C
        X_WO_start, source = self._start(context, previous)
        image = self._depth_in.Eval(context)
        h, w = self._intrinsics.height, self._intrinsics.width
        if X_WO_start is None:
            result, status = None, NOTHING_TO_TRACK
        elif (image.width(), image.height()) != (w, h):
            result, status = None, "no depth image (camera gated off)"
        else:
            frames += 1
            z = np.array(image.data[:, :, 0], dtype=np.float32)
            window = prediction_window(self._intrinsics, self._X_WC,
                                       self._model, X_WO_start,
                                       self._config.margin)
            if self._noise is not None:
                # Only the pixels the tracker reads (and the first frame
                # whole, for the table).
                noised = np.s_[:, :] if plane is None else window
                z[noised] = add_depth_noise(
                    z[noised], focal_length=self._intrinsics.fy,
                    config=self._noise,
                    rng=np.random.default_rng([self._seed, int(round(t * 1e6))]))
            if plane is None:
                plane = fit_table_plane(z, self._intrinsics,
                                        threshold=self._config.plane_threshold,
                                        seed=self._seed)
            exclude, T_robot = self._robot_pixels(context, z, window, plane,
                                                  T_robot)
            result = track_object(z, self._intrinsics, self._X_WC, self._model,
                                  X_WO_start, exclude=exclude,
                                  table_plane_C=plane, config=self._config)
            if source == "from recognition" and self._revolution is not None:
                result = self._with_recognition_turn(context, result)
            status = result.status + (f" ({source})" if result.valid else "")
        ok = result is not None and result.valid
        state.get_mutable_abstract_state(self._state).set_value(
            VisionTrackerState(
                valid=ok, recognised=ok and source == "from recognition",
                status=status,
                X_WO=result.X_WO if ok else previous.X_WO,
                covariance=result.covariance if ok else previous.covariance,
                stamp=t, frames=frames, table_plane_C=plane,
                T_robot_C=T_robot))

    def get_depth_image_input_port(self):
        return self._depth_in

    def get_measured_state_input_port(self):
        return self._state_in

    def get_recognition_input_port(self):
        return self._recognition_in

    def get_X_WO_prediction_input_port(self):
        return self._prediction_in

    def get_prediction_valid_input_port(self):
        return self._prediction_valid_in

    def get_X_WO_output_port(self):
        return self._X_WO_out

    def get_covariance_output_port(self):
        return self._covariance_out

    def get_valid_output_port(self):
        return self._valid_out

    def get_status_output_port(self):
        return self._status_out

    def get_stamp_output_port(self):
        return self._stamp_out

    def get_recognised_output_port(self):
        return self._recognised_out
