"""Intrinsic contact sensing: fingertip surfaces, contact localisation from
a fingertip wrench, and the F/T sensor noise model."""

from fusion_systems.contact_sensing.localisation import (ContactEstimate,
                                                         ContactEstimates,
                                                         localise_contact,
                                                         localise_contacts)
from fusion_systems.contact_sensing.noise import FingertipSensorConfig
from fusion_systems.contact_sensing.surfaces import Ellipsoid, Sphere

__all__ = ["ContactEstimate", "ContactEstimates", "Ellipsoid",
           "FingertipSensorConfig", "Sphere", "localise_contact",
           "localise_contacts"]
