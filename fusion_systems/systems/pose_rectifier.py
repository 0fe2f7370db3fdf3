"""PoseRectifier: fuses the vision pose with the localised fingertip contacts.

A discrete system at the tactile rate (100 Hz by default) wrapping
:func:`fusion_systems.pose_fitting.rectify_pose` (paper Section IV). It works
in the palm frame P, where a held object stays still: while two or more
fingers report a valid contact it fits the object model to the contacts,
starting from the vision estimate when the grasp begins and from its own
last estimate while the grasp holds (tracking); with fewer contacts it
passes the vision estimate through and says why in its status, unless what
touch told is newer than any valid vision (the contacts were lost while the
hand still occludes the object): then it holds the last fused pose in W,
and a retried closure starts from it.
"""

import dataclasses
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import LeafSystem

from fusion_systems.pose_fitting import (PoseFit, RectifierOptions,
                                         model_index, rectify_pose,
                                         support_conditioned)

MIN_CONTACTS = 2
NO_ESTIMATE = "no valid vision estimate yet"


@dataclasses.dataclass(frozen=True)
class ProbeContacts:
    """What an active-touch probe felt before the grasp, kept for the fits
    of the grasp that follows it.

    Attributes:
        p_W, n_W: (k, 3) the probe's contacts and their normals in W (the
            object stands still on the table between the probe and the
            grasp).
        p_P, n_P: the same in the palm frame P of the grasp's first fit
            (None before it), where a stable grasp keeps them.
        stage: "clearing" until the probe finger has let go, "waiting" for
            the grasp's first touch, "touched" once it came. Touch lost
            again before a grasp (a failed close, which may have pushed the
            object), or the grasp's end, drops the probe's contacts.
    """

    p_W: np.ndarray
    n_W: np.ndarray
    p_P: np.ndarray | None = None
    n_P: np.ndarray | None = None
    stage: str = "clearing"

    def after(self, count: int, grasped_before: bool):
        """These contacts one update later, with ``count`` fingers in
        contact now (None: dropped)."""
        if grasped_before and count < MIN_CONTACTS:
            return None  # the grasp ended
        if self.stage == "clearing" and count == 0:
            return dataclasses.replace(self, stage="waiting")
        if self.stage == "waiting" and count > 0:
            return dataclasses.replace(self, stage="touched")
        if self.stage == "touched" and count == 0 and not grasped_before:
            return None
        return self


@dataclasses.dataclass(frozen=True)
class RectifierEstimate:
    """The rectifier's state: everything its outputs report.

    Attributes:
        X_PO: the estimate in the palm frame P.
        X_WO: the same estimate in W (through the palm pose of the update).
        distances: (n,) distance of each finger's contact to the object's
            surface at ``X_PO`` (to the nearest model point's tangent
            plane), metres; NaN for a finger without contact.
        status: what the last update did, in words.
        solve_time: wall time of the last update's fit, seconds (0 when it
            did not fit).
        fused: whether the last update fitted the contacts.
        from_touch: whether the last update held a fused pose after the
            contacts were lost (no newer vision estimate).
        grasped: whether the last update saw enough contacts to fit (the
            next update then starts from ``X_PO``).
        X_WO_vision: the last valid vision estimate (None before the
            first), stood upright on the support plane when there is one.
        X_PO_vision: ``X_WO_vision_carried`` in P (None before any vision).
        X_WO_vision_carried: what vision alone would believe now (the
            vision-only baseline's estimate): the last valid vision
            estimate, latched in P while a grasp holds so it rides with the
            palm, then kept in W where the palm left it until vision sees
            the object again.
        solves: how many fits so far.
        fit: the last fit (its iteration history feeds the Fig. 4 plot).
        p_PC_fit: (n, 3) the contacts of the last fit, NaN for the fingers
            it did not use.
        covariance: (6, 6) the covariance of ``X_PO``'s error xi = [w; v]
            (X_PO_true = X_PO RigidTransform(RotationMatrix(w), v)): the
            fit's posterior, or the vision covariance passed through; None
            while nothing says how sure the estimate is.
        prior_covariance: the vision covariance latched when the grasp
            began, the prior of every fit of the grasp (None without one).
        X_PO_first: the grasp's first fit (stood on the support plane when
            there is one), the mean of that prior for every later fit of the
            grasp: a stable grasp keeps the object still in P.
        vision_covariance: the last valid vision estimate's covariance
            (None without one).
        probe: the contacts of an active-touch probe, kept for the fits of
            the grasp after it (None without one).
    """

    X_PO: RigidTransform
    X_WO: RigidTransform
    distances: np.ndarray
    status: str
    solve_time: float = 0.0
    fused: bool = False
    from_touch: bool = False
    grasped: bool = False
    X_WO_vision: RigidTransform | None = None
    X_PO_vision: RigidTransform | None = None
    X_WO_vision_carried: RigidTransform = RigidTransform()
    solves: int = 0
    fit: PoseFit | None = None
    p_PC_fit: np.ndarray | None = None
    covariance: np.ndarray | None = None
    prior_covariance: np.ndarray | None = None
    X_PO_first: RigidTransform | None = None
    vision_covariance: np.ndarray | None = None
    probe: ProbeContacts | None = None


def _checked_model(model_points_O, model_normals_O):
    points = np.asarray(model_points_O, float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 3:
        raise ValueError(
            f"model_points_O must be (N, 3) with N >= 3, got {points.shape}")
    if model_normals_O is None:
        return points, None
    normals = np.asarray(model_normals_O, float)
    if normals.shape != points.shape:
        raise ValueError("model_normals_O must match model_points_O's shape "
                         f"{points.shape}, got {normals.shape}")
    return points, normals


class PoseRectifier(LeafSystem):
    """Rectifies the vision pose of a grasped object with fingertip contacts.

    .. pydrake_system::

        name: PoseRectifier
        input_ports:
        - X_WO_vision
        - vision_valid
        - vision_covariance (optional)
        - p_PC
        - n_PC
        - valid
        - fingertip_p_PT
        - X_WP
        - probing (optional)
        output_ports:
        - X_PO
        - X_WO
        - distances
        - status
        - solve_time
        - fit
        - valid
        - X_WO_vision_carried
        - covariance

    Inputs: ``X_WO_vision`` (abstract RigidTransform), ``vision_valid`` (1)
    and, optionally, ``vision_covariance`` (abstract 6 x 6 array, the
    covariance of the vision estimate's error in the convention of
    ``rectify_pose``'s ``prior_covariance``; non-finite means unknown) from the vision estimator; ``p_PC``, ``n_PC`` (3n, contact points and
    normals in P), ``valid`` (n, 1.0 where a finger is in contact) and
    ``fingertip_p_PT`` (3n, the tip sphere centres in P) from the contact
    localiser; ``X_WP`` (abstract RigidTransform), the palm pose in W by the
    robot's kinematic model (the localiser's). ``probing`` (1), from the
    grasp controller, is 1 while an active-touch probe is out: the contacts
    then felt are kept in W and enter every fit of the grasp that follows
    as extra contacts (in the palm frame of its first fit from then on).

    Outputs, all from state: ``X_PO`` and ``X_WO`` (abstract RigidTransform),
    ``distances`` (n, metres, NaN without contact), ``status`` (abstract
    str), ``solve_time`` (1, seconds of the last fit), ``fit`` (abstract,
    the last ``PoseFit`` or None), ``valid`` (1, 1.0 once there is an
    estimate: a vision pose has been seen), ``X_WO_vision_carried``
    (abstract RigidTransform: the held vision pose, riding with the palm
    while the grasp holds; what vision alone would say, for comparison) and
    ``covariance`` (36, the estimate's error covariance, NaN while unknown).

    With ``vision_covariance`` connected, the vision covariance latched when
    a grasp begins is the prior of every fit of that grasp (a MAP fit of
    vision and touch, conservative while tracking: the prior is not
    narrowed by the fits before it, and is centred on the grasp's first fit), and the fit's posterior covariance is
    the output.

    The vision estimate is held while the vision estimator reports it
    invalid (the hand occludes the object), so the last valid one is used.
    The fingers not in contact enter the fit as obstacles (their tip
    centres in P), so it does not push the object into them.
    """

    def __init__(self, *, model_points_O: np.ndarray,
                 model_normals_O: np.ndarray | None = None,
                 model_sigmas_O: np.ndarray | None = None,
                 num_fingers: int = 4, period: float = 0.01,
                 method: str = "fast",
                 options: RectifierOptions | None = None,
                 enabled: bool = True, refit_distance: float = 2.5e-4,
                 support_z_W: float | None = None,
                 support_sigma: tuple[float, float] = (5e-4, 8.7e-3)):
        """
        Args:
            model_points_O, model_normals_O: (N, 3) the object model's
                surface points in O and their outward normals (or None).
            model_sigmas_O: (N,) each point's own error (m, along its
                normal; an acquired model's ``ObjectModel.sigmas_O``), which
                weighs the contacts in the fits with a vision prior; None:
                the points are taken as the surface.
            num_fingers: n, the number of fingertips.
            period: the update period, seconds (1 / tactile rate).
            method, options: passed to ``rectify_pose``.
            enabled: False gives the vision-only baseline: no fit; the
                outputs are ``X_WO_vision_carried``.
            refit_distance: while tracking, the fit is redone only when a
                contact has moved this far in P (m) since the last fit, or
                the set of fingers in contact changed.
            support_z_W: the height in W of the plane the object stands
                upright on until it is grasped (the table top, as the robot
                believes it), or None. Each vision estimate, and the first
                fit of each grasp, is then stood upright on it (x, y and yaw
                kept): side contacts leave the height along the object's
                axis free (and, on a symmetric object, which end is up).
            support_sigma: (m, rad) how well the support fixes the height
                and the tilt of that first fit: the prior of the grasp's
                later fits is the vision covariance conditioned on them.
        """
        super().__init__()
        points, model_normals_O = _checked_model(model_points_O,
                                                 model_normals_O)
        for name, value, ok, expected in (
                ("num_fingers", num_fingers, num_fingers >= 1, ">= 1"),
                ("period", period, period > 0, "positive"),
                ("refit_distance", refit_distance, refit_distance >= 0,
                 ">= 0")):
            if not ok:
                raise ValueError(f"{name} must be {expected}, got {value}")
        self._refit_distance = float(refit_distance)
        self._support_z_W = None if support_z_W is None else float(support_z_W)
        self._support_sigma = tuple(float(x) for x in support_sigma)
        self._points_O = points
        self._normals_O = model_normals_O
        self._sigmas_O = (None if model_sigmas_O is None
                          else np.asarray(model_sigmas_O, float))
        # The fit's own model index (cached by rectify_pose too): distances
        # to the sampled surface, point-to-plane.
        self._index = model_index(points, model_normals_O, self._sigmas_O)
        self._n = int(num_fingers)
        self._method = method
        self._options = options
        self._enabled = bool(enabled)

        n = self._n
        self._X_WO_vision_port = self.DeclareAbstractInputPort(
            "X_WO_vision", AbstractValue.Make(RigidTransform()))
        self._vision_valid_port = self.DeclareVectorInputPort("vision_valid", 1)
        self._vision_covariance_port = self.DeclareAbstractInputPort(
            "vision_covariance", AbstractValue.Make(np.eye(6)))
        self._p_PC_port = self.DeclareVectorInputPort("p_PC", 3 * n)
        self._n_PC_port = self.DeclareVectorInputPort("n_PC", 3 * n)
        self._valid_port = self.DeclareVectorInputPort("valid", n)
        self._p_PT_port = self.DeclareVectorInputPort("fingertip_p_PT", 3 * n)
        self._X_WP_port = self.DeclareAbstractInputPort(
            "X_WP", AbstractValue.Make(RigidTransform()))
        self._probing_port = self.DeclareVectorInputPort("probing", 1)

        initial = RectifierEstimate(
            X_PO=RigidTransform(), X_WO=RigidTransform(),
            distances=np.full(n, np.nan),
            status=NO_ESTIMATE)
        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(initial))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

        self._declare_outputs(n)

    def _declare_outputs(self, n: int) -> None:
        state = {self.abstract_state_ticket(self._state_index)}

        def output(name, model, field):
            def calc(context, value):
                value.set_value(getattr(self._estimate(context), field))
            return self.DeclareAbstractOutputPort(
                name, lambda: AbstractValue.Make(model), calc,
                prerequisites_of_calc=state)

        self._X_PO_port = output("X_PO", RigidTransform(), "X_PO")
        self._X_WO_port = output("X_WO", RigidTransform(), "X_WO")
        self._distances_port = self.DeclareVectorOutputPort(
            "distances", n,
            lambda context, out: out.SetFromVector(
                self._estimate(context).distances),
            prerequisites_of_calc=state)
        self._status_port = output("status", "", "status")
        self._solve_time_port = self.DeclareVectorOutputPort(
            "solve_time", 1,
            lambda context, out: out.SetAtIndex(
                0, self._estimate(context).solve_time),
            prerequisites_of_calc=state)
        self._fit_port = self.DeclareAbstractOutputPort(
            "fit", lambda: AbstractValue.Make(object()),
            lambda context, value: value.set_value(self._estimate(context).fit),
            prerequisites_of_calc=state)
        self._X_WO_vision_carried_port = output(
            "X_WO_vision_carried", RigidTransform(), "X_WO_vision_carried")
        self._estimate_valid_port = self.DeclareVectorOutputPort(
            "valid", 1,
            lambda context, out: out.SetAtIndex(
                0, float(self._estimate(context).X_WO_vision is not None)),
            prerequisites_of_calc=state)
        self._covariance_port = self.DeclareVectorOutputPort(
            "covariance", 36, self._calc_covariance,
            prerequisites_of_calc=state)

    def _calc_covariance(self, context, out) -> None:
        covariance = self._estimate(context).covariance
        out.SetFromVector(np.full(36, np.nan) if covariance is None
                          else covariance.ravel())

    def _estimate(self, context) -> RectifierEstimate:
        return context.get_abstract_state(self._state_index).get_value()

    def estimate(self, context) -> RectifierEstimate:
        """The current estimate (this system's state) in ``context``."""
        return self._estimate(context)

    def get_X_WO_vision_input_port(self):
        return self._X_WO_vision_port

    def get_vision_valid_input_port(self):
        return self._vision_valid_port

    def get_vision_covariance_input_port(self):
        return self._vision_covariance_port

    def get_p_PC_input_port(self):
        return self._p_PC_port

    def get_n_PC_input_port(self):
        return self._n_PC_port

    def get_valid_input_port(self):
        return self._valid_port

    def get_fingertip_p_PT_input_port(self):
        return self._p_PT_port

    def get_X_WP_input_port(self):
        return self._X_WP_port

    def get_probing_input_port(self):
        return self._probing_port

    def get_X_PO_output_port(self):
        return self._X_PO_port

    def get_X_WO_output_port(self):
        return self._X_WO_port

    def get_distances_output_port(self):
        return self._distances_port

    def get_status_output_port(self):
        return self._status_port

    def get_solve_time_output_port(self):
        return self._solve_time_port

    def get_fit_output_port(self):
        return self._fit_port

    def get_valid_output_port(self):
        return self._estimate_valid_port

    def get_X_WO_vision_carried_output_port(self):
        return self._X_WO_vision_carried_port

    def get_covariance_output_port(self):
        return self._covariance_port

    def _distances(self, X_PO: RigidTransform, p_PC: np.ndarray,
                   mask: np.ndarray) -> np.ndarray:
        distances = np.full(self._n, np.nan)
        if mask.any():
            p_OC = X_PO.inverse().multiply(p_PC[mask].T).T
            distances[mask] = self._index.surface_distances(p_OC)
        return distances

    def _upright_on_support(self, X_WO: RigidTransform) -> RigidTransform:
        """X_WO turned upright (its yaw kept) and moved along +z of W so the
        model's lowest point is on the support plane."""
        R_WO = RotationMatrix.MakeZRotation(
            RollPitchYaw(X_WO.rotation()).yaw_angle())
        z_W = (R_WO.matrix() @ self._points_O.T)[2]
        p_WO = X_WO.translation().copy()
        p_WO[2] = self._support_z_W - z_W.min()
        return RigidTransform(R_WO, p_WO)

    def _read(self, context, previous: RectifierEstimate) -> "_Inputs":
        vision_now = self._vision_valid_port.Eval(context)[0] > 0.5
        X_WO_vision = previous.X_WO_vision
        vision_covariance = previous.vision_covariance
        if vision_now:
            X_WO_vision = self._X_WO_vision_port.Eval(context)
            if self._support_z_W is not None:
                X_WO_vision = self._upright_on_support(X_WO_vision)
            vision_covariance = None
            if self._vision_covariance_port.HasValue(context):
                covariance = np.asarray(
                    self._vision_covariance_port.Eval(context), float)
                if np.all(np.isfinite(covariance)):
                    vision_covariance = covariance
        X_WP = self._X_WP_port.Eval(context)
        p_PC = self._p_PC_port.Eval(context).reshape(self._n, 3)
        n_PC = self._n_PC_port.Eval(context).reshape(self._n, 3)
        mask = self._valid_port.Eval(context) > 0.5
        probe = previous.probe
        if (self._probing_port.HasValue(context)
                and self._probing_port.Eval(context)[0] > 0.5):
            if mask.any():  # the latest reading, the probe pressing most
                probe = ProbeContacts(
                    p_W=X_WP.multiply(p_PC[mask].T).T,
                    n_W=(X_WP.rotation().matrix() @ n_PC[mask].T).T)
        elif probe is not None:
            probe = probe.after(int(mask.sum()), previous.grasped)
        return _Inputs(
            vision_now=vision_now, X_WO_vision=X_WO_vision,
            vision_covariance=vision_covariance, X_WP=X_WP, p_PC=p_PC,
            n_PC=n_PC, mask=mask,
            p_PT=self._p_PT_port.Eval(context).reshape(self._n, 3),
            probe=probe)

    def _carried_vision(self, previous: RectifierEstimate, u: "_Inputs"):
        """What vision alone would believe, in P: latched while the grasp
        holds, then kept in W until a new vision estimate comes."""
        if u.count >= MIN_CONTACTS and previous.grasped:
            return previous.X_PO_vision
        if u.X_WO_vision is not None and (u.vision_now
                                          or previous.X_PO_vision is None):
            return u.X_WP.inverse() @ u.X_WO_vision
        if u.X_WO_vision is not None:
            return u.X_WP.inverse() @ previous.X_WO_vision_carried
        return None

    def _update(self, context, state) -> None:
        previous = self._estimate(context)
        u = self._read(context, previous)
        X_PO_vision = self._carried_vision(previous, u)

        def store(X_PO, status, **kwargs):
            kwargs.setdefault("covariance", u.vision_covariance)
            kwargs.setdefault("probe", u.probe)
            state.get_mutable_abstract_state(self._state_index).set_value(
                RectifierEstimate(
                    X_PO=X_PO, X_WO=u.X_WP @ X_PO,
                    distances=self._distances(X_PO, u.p_PC, u.mask),
                    status=status, X_WO_vision=u.X_WO_vision,
                    X_PO_vision=X_PO_vision,
                    X_WO_vision_carried=(previous.X_WO if X_PO_vision is None
                                         else u.X_WP @ X_PO_vision),
                    vision_covariance=u.vision_covariance,
                    solves=previous.solves + kwargs.pop("new_solves", 0),
                    **kwargs))

        self._step(previous, u, X_PO_vision, store)

    def _step(self, previous: RectifierEstimate, u: "_Inputs", X_PO_vision,
              store) -> None:
        tracking = previous.grasped
        if u.X_WO_vision is None and not tracking:
            store(u.X_WP.inverse() @ previous.X_WO, NO_ESTIMATE)
            return
        # What touch told (a fit, or one held since) is newer than a vision
        # estimate that is not valid now (the hand occludes the object, or
        # the camera is off): a new grasp starts from it, and without one
        # it is kept in W.
        touch_is_newer = self._enabled and (
            previous.fused or previous.from_touch) and not u.vision_now
        if tracking:
            X_PO_start, prior = previous.X_PO, previous.prior_covariance
        elif touch_is_newer:
            X_PO_start = u.X_WP.inverse() @ previous.X_WO
            prior = previous.covariance
        else:
            X_PO_start = u.X_WP.inverse() @ u.X_WO_vision
            prior = u.vision_covariance
        count = u.count
        if count < MIN_CONTACTS and not self._enabled:
            store(X_PO_vision, "vision only (rectifier off): "
                  f"{count} valid contact(s)")
        elif count < MIN_CONTACTS and touch_is_newer:
            store(X_PO_start, f"holding the last fused pose: {count} valid "
                  f"contact(s), need {MIN_CONTACTS} to fit, and no newer "
                  "vision", from_touch=True, covariance=prior)
        elif count < MIN_CONTACTS:
            store(u.X_WP.inverse() @ u.X_WO_vision,
                  f"vision pass-through: {count} valid contact(s), need "
                  f"{MIN_CONTACTS} to fit")
        elif not self._enabled:
            store(X_PO_vision, "vision only (rectifier off): the vision pose "
                  f"rides with the palm, {count} contacts", grasped=True)
        elif tracking and self._contacts_still(previous, u):
            store(previous.X_PO, f"fused {count} contacts (tracking, "
                  "contacts still)", fused=True, grasped=True,
                  fit=previous.fit, p_PC_fit=previous.p_PC_fit,
                  covariance=previous.covariance, prior_covariance=prior,
                  X_PO_first=previous.X_PO_first)
        else:
            start_name = ("tracking" if tracking else
                          "from touch" if touch_is_newer else "from vision")
            self._fit(u, X_PO_start, prior, tracking, start_name, store,
                      X_PO_first=previous.X_PO_first)

    def _contacts_still(self, previous: RectifierEstimate, u) -> bool:
        if previous.p_PC_fit is None:
            return False
        moved = np.linalg.norm(u.p_PC - previous.p_PC_fit, axis=1)
        same_fingers = np.array_equal(u.mask, np.isfinite(moved))
        return same_fingers and bool(np.all(moved[u.mask]
                                            <= self._refit_distance))

    def _fit(self, u, X_PO_start, prior, tracking, start_name, store,
             X_PO_first=None) -> None:
        # A tracking fit starts from the last one, its prior centred on the
        # grasp's first fit: re-centred on each fit instead, the directions
        # the contacts leave free (a can's axial slide and turn) drift.
        probe, p_PC, n_PC = self._with_probe(u, tracking)
        start = time.perf_counter()
        try:
            fit = rectify_pose(
                self._points_O, p_PC, X_PO_start,
                method=self._method, n_PC=n_PC,
                normals_O=self._normals_O, options=self._options,
                obstacles_P=u.p_PT[~u.mask], prior_covariance=prior,
                X_PO_prior=X_PO_first if tracking else None,
                model_sigmas_O=self._sigmas_O)
        except (ValueError, RuntimeError) as error:  # never crash the run
            store(X_PO_start, f"fit failed ({error}); kept the "
                  f"{'last' if tracking else 'vision'} estimate",
                  grasped=True, covariance=prior, prior_covariance=prior,
                  X_PO_first=X_PO_first)
            return
        X_PO = fit.X_PO
        if not tracking and self._support_z_W is not None:
            # The grasp begins with the object standing on the table: keep
            # the fit's position and heading, not a tilt (or a turn upside
            # down, which side contacts on a symmetric object allow), and
            # hold the height and tilt to that in the grasp's later fits.
            X_WO = self._upright_on_support(u.X_WP @ X_PO)
            X_PO = u.X_WP.inverse() @ X_WO
            if prior is not None:
                prior = support_conditioned(prior, X_WO.rotation().matrix(),
                                            *self._support_sigma)
        solve_time = time.perf_counter() - start
        probed = (f" and {len(p_PC) - u.count} probe contact(s)"
                  if len(p_PC) > u.count else "")
        store(X_PO,
              f"fused {u.count} contacts{probed} ({start_name}, "
              f"{fit.iterations} iterations)", probe=probe,
              solve_time=solve_time, fused=True, grasped=True, fit=fit,
              p_PC_fit=np.where(u.mask[:, None], u.p_PC, np.nan),
              new_solves=1, covariance=fit.covariance, prior_covariance=prior,
              X_PO_first=X_PO_first if tracking else X_PO)


    @staticmethod
    def _with_probe(u, tracking: bool):
        """The probe's contacts (latched in P at the grasp's first fit) and
        the fit's contacts and normals in P with them."""
        probe = u.probe
        p_PC, n_PC = u.p_PC[u.mask], u.n_PC[u.mask]
        if probe is None or probe.stage == "clearing":
            return probe, p_PC, n_PC
        if not tracking:
            X_PW = u.X_WP.inverse()
            probe = dataclasses.replace(
                probe, p_P=X_PW.multiply(probe.p_W.T).T,
                n_P=(X_PW.rotation().matrix() @ probe.n_W.T).T)
        if probe.p_P is None:
            return probe, p_PC, n_PC
        return (probe, np.vstack([p_PC, probe.p_P]),
                np.vstack([n_PC, probe.n_P]))


@dataclasses.dataclass(frozen=True)
class _Inputs:
    """One update's inputs (the vision pose and covariance held)."""

    vision_now: bool
    X_WO_vision: RigidTransform | None
    vision_covariance: np.ndarray | None
    X_WP: RigidTransform
    p_PC: np.ndarray
    n_PC: np.ndarray
    mask: np.ndarray
    p_PT: np.ndarray
    probe: ProbeContacts | None = None

    @property
    def count(self) -> int:
        return int(self.mask.sum())
