"""Pose rectification: fit a grasped object's model to the fingers' contacts.

``rectify_pose(model_points_O, p_PC, X_PO_init, method=...)`` implements the
Levenberg-Marquardt fit of Bimbo et al. (Section IV, ``method="paper"``) and
our faster, robust variant (``method="fast"``). Pure numpy/scipy/pydrake math.
"""

from fusion_systems.pose_fitting.model_index import ModelIndex, model_index
from fusion_systems.pose_fitting.rectify import METHODS, rectify_pose
from fusion_systems.pose_fitting.result import PoseFit, RectifierOptions

__all__ = ["METHODS", "ModelIndex", "PoseFit", "RectifierOptions",
           "model_index", "rectify_pose"]
