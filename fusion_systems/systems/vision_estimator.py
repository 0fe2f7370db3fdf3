"""The vision pose estimate as a Drake system (paper Section III-A-2)."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, ImageRgba8U

from fusion_systems.model_store.record import ObjectModel
from fusion_systems.vision.camera import CameraIntrinsics
from fusion_systems.vision.config import VisionPoseEstimatorConfig
from fusion_systems.vision.colour_noise import add_colour_noise
from fusion_systems.vision.depth_noise import add_depth_noise
from fusion_systems.vision.geometric_recognition import RECOGNISERS
from fusion_systems.vision.recognition import RecognitionResult, check_feature_settings
from fusion_systems.vision.uncertainty import calibration_covariance, fuse_poses

__all__ = ["VisionPoseEstimator", "VisionPoseEstimatorConfig"]

NO_ESTIMATE_YET = "no estimate yet"
# What an empty (0 x 0) frame gives: a camera gated off (``CameraGate``).
NO_IMAGE = "no image (camera off)"


def _suffix(camera: int) -> str:
    return "" if camera == 0 else f"_{camera}"


def _checked_camera(intrinsics, X_WC, where: str):
    """(CameraIntrinsics, X_WC) of one camera, or a clear error."""
    name = f"{where}: " if where else ""
    if isinstance(intrinsics, CameraInfo):
        intrinsics = CameraIntrinsics.from_camera_info(intrinsics)
    if not isinstance(intrinsics, CameraIntrinsics):
        raise ValueError(f"{name}intrinsics must be CameraIntrinsics or "
                         f"CameraInfo, got {type(intrinsics)}")
    if not isinstance(X_WC, RigidTransform):
        raise ValueError(f"{name}X_WC must be a RigidTransform, got {type(X_WC)}")
    return intrinsics, X_WC


class VisionPoseEstimator(LeafSystem):
    """Recognises the object in the camera images and estimates its pose in W.

    .. pydrake_system::

        name: VisionPoseEstimator
        input_ports:
        - color_image
        - depth_image
        - color_image_1 (one per more camera)
        - depth_image_1
        output_ports:
        - model_name
        - X_WO
        - confidence
        - status
        - valid
        - covariance
        - result

    ``color_image`` (ImageRgba8U) and ``depth_image`` (ImageDepth32F, m) come
    from one registered RGB-D camera (e.g. an ``RgbdSensor``). Every
    ``period`` the system runs ``recognition.recognise`` against its models
    and stores the result; all outputs come from that state, so the system
    has no direct feedthrough. ``model_name`` (str) and ``X_WO``
    (RigidTransform, the model frame O in W through the calibrated camera
    pose) hold the last successful estimate (""/identity before the first);
    ``valid`` (1) is 1.0 when the latest update succeeded and 0.0 otherwise;
    ``confidence`` (1) is the latest update's number of feature inliers;
    ``status`` (str) is "ok", "recognised by geometry (few features)" (a
    pose from few feature matches confirmed by the depth image), or why the
    latest update failed (too few matches, e.g. when the fingers occlude the
    object, bad images, ``NO_IMAGE`` for an empty frame, ...);
    ``covariance`` (a 6x6 numpy array) is the covariance of the error
    xi = [w; v] of the last successful ``X_WO``, defined by X_WO_true =
    X_WO * RigidTransform(RotationMatrix(w), v) (object frame, rad and m):
    the registration's (``RecognitionResult.covariance_O``) plus the camera
    calibration's (``config.calibration_sigma_m`` / ``_rad``), see
    ``vision.uncertainty``; infinite on the diagonal before the first;
    ``result`` is the latest ``RecognitionResult`` (stage errors, timing).
    The system never raises during simulation.

    The recogniser is ``config.options.method``'s (``"sift"``, ``"fpfh"`` or
    ``"combined"``, see ``vision.geometric_recognition``). With more
    cameras (``more_cameras``, their images on ``color_image_k`` and
    ``depth_image_k``, k = 1, 2, ...), the object is recognised in every
    image and the successful poses are fused by their covariances (each
    the registration's plus its own camera's calibration's; the cameras'
    calibration errors are independent): ``X_WO`` and ``covariance`` are
    the fused ones, ``confidence`` the sum, ``valid`` 1.0 when any camera
    succeeded, ``status`` and ``result`` (its pose the fused one) those of
    the successful camera with the most confidence; when every camera
    failed, ``status`` lists each camera's reason.
    """

    def __init__(self, models: Sequence[ObjectModel] | str | os.PathLike,
                 intrinsics: CameraIntrinsics | CameraInfo,
                 X_WC: RigidTransform, *,
                 config: VisionPoseEstimatorConfig | None = None,
                 more_cameras: Sequence[tuple] = ()):
        """
        Args:
            models: the known objects, or the path of a model database
                (``fusion_systems.model_store.database``), read once here.
            intrinsics: the camera's intrinsics.
            X_WC: the camera's calibrated pose in W (e.g. from
                ``calibration.calibrate_camera``).
            config: rate, recognition options, optional depth noise.
            more_cameras: ``(intrinsics, X_WC)`` of each further camera
                (its calibrated pose).
        """
        super().__init__()
        if config is None:
            config = VisionPoseEstimatorConfig()
        if not isinstance(config, VisionPoseEstimatorConfig):
            raise ValueError(f"config must be a VisionPoseEstimatorConfig, got {config!r}")
        config = dataclasses.replace(config)
        if isinstance(models, (str, os.PathLike)):
            from fusion_systems.model_store.database import ModelDatabase
            with ModelDatabase(models, flag="r") as database:
                models = database.load_all()
        models = list(models)
        if not models or not all(isinstance(m, ObjectModel) for m in models):
            raise ValueError("models must be a non-empty sequence of ObjectModel "
                             "or a model database path")
        if config.options.method != "fpfh":
            # Here, not at the first frame, so that the simulation never stops.
            check_feature_settings(models, config.options)
        self._cameras = [_checked_camera(intrinsics, X_WC, "")] + [
            _checked_camera(*camera, f"more_cameras[{k}]")
            for k, camera in enumerate(more_cameras)]
        self._models = models
        self._intrinsics, self._X_WC = self._cameras[0]
        self._config = config
        self._recognise = RECOGNISERS[config.options.method]

        self._image_inputs = [(
            self.DeclareAbstractInputPort(f"color_image{_suffix(k)}",
                                          AbstractValue.Make(ImageRgba8U())),
            self.DeclareAbstractInputPort(f"depth_image{_suffix(k)}",
                                          AbstractValue.Make(ImageDepth32F())))
            for k in range(len(self._cameras))]
        self._color_image_input, self._depth_image_input = self._image_inputs[0]
        self._name_state = self.DeclareAbstractState(AbstractValue.Make(""))
        self._pose_state = self.DeclareAbstractState(
            AbstractValue.Make(RigidTransform()))
        self._status_state = self.DeclareAbstractState(
            AbstractValue.Make(NO_ESTIMATE_YET))
        self._result_state = self.DeclareAbstractState(
            AbstractValue.Make(RecognitionResult(status=NO_ESTIMATE_YET)))
        self._confidence_state = self.DeclareDiscreteState(1)
        self._valid_state = self.DeclareDiscreteState(1)
        self._covariance_state = self.DeclareAbstractState(
            AbstractValue.Make(np.diag(np.full(6, np.inf))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.period, 0.0, self._update)
        # Lets a caller (or a test) update on demand: ExecuteForcedEvents.
        self.DeclareForcedUnrestrictedUpdateEvent(self._update)
        self._model_name_output = self.DeclareStateOutputPort(
            "model_name", self._name_state)
        self._X_WO_output = self.DeclareStateOutputPort("X_WO", self._pose_state)
        self._confidence_output = self.DeclareStateOutputPort(
            "confidence", self._confidence_state)
        self._status_output = self.DeclareStateOutputPort("status", self._status_state)
        self._valid_output = self.DeclareStateOutputPort("valid", self._valid_state)
        self._covariance_output = self.DeclareStateOutputPort(
            "covariance", self._covariance_state)
        self._result_output = self.DeclareStateOutputPort("result", self._result_state)

    def get_color_image_input_port(self):
        return self._color_image_input

    def get_depth_image_input_port(self):
        return self._depth_image_input

    def get_model_name_output_port(self):
        return self._model_name_output

    def get_X_WO_output_port(self):
        return self._X_WO_output

    def get_confidence_output_port(self):
        return self._confidence_output

    def get_status_output_port(self):
        return self._status_output

    def get_valid_output_port(self):
        return self._valid_output

    def get_covariance_output_port(self):
        return self._covariance_output

    def get_result_output_port(self):
        return self._result_output

    @property
    def period(self) -> float:
        return self._config.period

    @property
    def models(self) -> list[ObjectModel]:
        return list(self._models)

    def Estimate(self, context, camera: int = 0) -> RecognitionResult:
        """Runs recognition on one camera's current images (no state
        change).

        Bad images give a failed result whose status says why."""
        intrinsics, X_WC = self._cameras[camera]
        color_input, depth_input = self._image_inputs[camera]
        h, w = intrinsics.height, intrinsics.width
        if not (color_input.HasValue(context) and depth_input.HasValue(context)):
            return RecognitionResult(status="images not connected")
        color = color_input.Eval(context)
        depth = depth_input.Eval(context)
        if color.size() == 0 or depth.size() == 0:
            return RecognitionResult(status=NO_IMAGE)
        if (color.width(), color.height()) != (w, h) or (
                depth.width(), depth.height()) != (w, h):
            return RecognitionResult(
                status=f"image size {color.width()}x{color.height()} (colour), "
                       f"{depth.width()}x{depth.height()} (depth); expected {w}x{h}")
        z = np.array(depth.data[:, :, 0], dtype=np.float32)
        rgb = color.data[:, :, :3]
        # Camera 0 draws from the streams it always did; camera k from its own.
        stream = [] if camera == 0 else [camera]
        time_us = int(round(context.get_time() * 1e6))
        noise = self._config.depth_noise
        if noise is not None:
            z = add_depth_noise(z, focal_length=intrinsics.fy, config=noise,
                                rng=np.random.default_rng(
                                    [self._config.seed, time_us] + stream))
        if self._config.colour_noise is not None:
            rgb = add_colour_noise(rgb, config=self._config.colour_noise,
                                   rng=np.random.default_rng(
                                       [self._config.seed, time_us, 1] + stream))
        try:
            return self._recognise(rgb, z, intrinsics, self._models, X_WC=X_WC,
                                   options=self._config.options)
        except (ValueError, RuntimeError) as e:
            return RecognitionResult(status=f"error: {e}")

    def _fused(self, context) -> tuple[RecognitionResult, np.ndarray | None]:
        """Every camera's result fused: (result to report, covariance of
        its X_WO, None on failure)."""
        results = [self.Estimate(context, k) for k in range(len(self._cameras))]
        good = [(k, r) for k, r in enumerate(results) if r.success]
        if len(results) == 1:
            return results[0], self.Covariance(results[0]) if good else None
        best = max(results, key=lambda r: (r.success, r.confidence))
        status = "; ".join(f"camera {k}: {r.status}" for k, r in enumerate(results))
        if not good:
            return dataclasses.replace(best, status=status), None
        X_WO, covariance = fuse_poses(
            [r.X_WO for _, r in good],
            [self.Covariance(r) for _, r in good])
        fused = dataclasses.replace(
            best, X_WO=X_WO, translation_W=X_WO.translation().copy(),
            quaternion_wxyz=X_WO.rotation().ToQuaternion().wxyz(),
            confidence=float(sum(r.confidence for _, r in good)))
        return fused, covariance

    def _update(self, context, state):
        result, covariance = self._fused(context)
        state.get_mutable_abstract_state(int(self._result_state)).set_value(result)
        state.get_mutable_abstract_state(int(self._status_state)).set_value(
            result.status)
        state.get_mutable_discrete_state(int(self._valid_state)).set_value(
            [1.0 if result.success else 0.0])
        state.get_mutable_discrete_state(int(self._confidence_state)).set_value(
            [result.confidence])
        if result.success:
            state.get_mutable_abstract_state(int(self._name_state)).set_value(
                result.model_name)
            state.get_mutable_abstract_state(int(self._pose_state)).set_value(
                result.X_WO)
            state.get_mutable_abstract_state(int(self._covariance_state)).set_value(
                covariance)

    def Covariance(self, result: RecognitionResult) -> np.ndarray:
        """The 6x6 covariance of a successful result's ``X_WO`` from one
        camera (see the class doc): registration plus calibration."""
        return result.covariance_O + calibration_covariance(
            result.X_CO, self._config.calibration_sigma_m,
            self._config.calibration_sigma_rad)
