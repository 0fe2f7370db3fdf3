"""Visuo-tactile in-hand object pose estimation on Drake.

Units are metres, radians, newtons and seconds throughout. Frames follow
Drake's monogram notation: ``X_PO`` is the pose of the object frame O in the
palm frame P, ``p_PC`` a contact position in P, ``F_S`` a spatial force
[torque; force] expressed in the sensor frame S.
"""

__version__ = "0.1.0"
