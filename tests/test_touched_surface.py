"""A fingertip touches the surface the camera sees: a scanned YCB object's
collision geometry is its scan (a rigid-hydroelastic surface mesh that the
compliant pads press into), not the scan's convex hull. The hull stood up
to 8 mm proud of the cracker box's scanned face, so contacts the localiser
placed within 0.5 mm of where the tips really touched lay 4-7 mm off the
surface the camera acquired."""

import functools

import numpy as np
import pytest
import trimesh
from pydrake.geometry import (AddCompliantHydroelasticProperties,
                              HydroelasticContactRepresentation,
                              ProximityProperties, Sphere)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import (AddMultibodyPlant, MultibodyPlantConfig)
from pydrake.systems.framework import DiagramBuilder

from conftest import load_module
from fusion_systems import objects
from fusion_systems.paths import MODELS_DIR, PROJECT_ROOT, make_parser

touched_surface = load_module(PROJECT_ROOT / "benchmarks" / "touched_surface.py",
                              "touched_surface")
# The hand's compliant tip and the YCB models' mesh URL, from the scripts
# that write hand_arm_compliant.sdf and the objects' SDFormat files.
hand_arm = load_module(MODELS_DIR / "hand_arm" / "generate.py", "hand_arm_generate")
generate_ycb = load_module(MODELS_DIR / "objects" / "generate_ycb.py", "generate_ycb")

TIP_RADIUS = hand_arm.TIP_RADIUS
PRESS = 1e-3  # how far the tip's sphere reaches into the surface it aims at


def contact_surfaces(name: str, p_OS: np.ndarray):
    """The hydroelastic contact surfaces between the object at the origin
    and a compliant tip sphere centred at ``p_OS`` (the object's frame O is
    its body frame)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=1e-3, contact_model="hydroelastic_with_fallback"), builder)
    make_parser(plant).AddModels(url=objects.object_sdf_url(name))
    properties = ProximityProperties()
    AddCompliantHydroelasticProperties(hand_arm.TIP_MESH_RESOLUTION,
                                       hand_arm.DRAGON_SKIN_30_MODULUS, properties)
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(p_OS),
                                    Sphere(TIP_RADIUS), "tip", properties)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = scene_graph.get_query_output_port().Eval(
        scene_graph.GetMyContextFromRoot(context))
    return query.ComputeContactSurfaces(
        HydroelasticContactRepresentation.kPolygon)


@functools.lru_cache(maxsize=None)
def deepest_dent(name: str):
    """(point on the hull farthest from the scan, the hull's outward normal
    there, the scan's nearest point, their distance)."""
    points, normals, nearest, distance = touched_surface.hull_to_scan(name)
    i = int(np.argmax(distance))
    return points[i], normals[i], nearest[i], distance[i]


def test_a_tip_touches_the_cracker_box_where_its_scan_is_not_its_hull():
    mesh = objects.object_mesh("003_cracker_box")
    p_hull, n_hull, p_scan, gap = deepest_dent("003_cracker_box")
    # The scan's dent is deep enough for the test to mean something.
    assert gap > 4 * PRESS
    # Pressed 1 mm into the hull there, the tip meets nothing: the object's
    # surface is the scan, several mm farther in.
    assert contact_surfaces(
        "003_cracker_box", p_hull + (TIP_RADIUS - PRESS) * n_hull) == []
    # Pressed 1 mm into the scan along the same line, it touches the scan.
    surfaces = contact_surfaces(
        "003_cracker_box", p_scan + (TIP_RADIUS - PRESS) * n_hull)
    assert len(surfaces) == 1
    centroid = surfaces[0].centroid()
    _, distance, _ = trimesh.proximity.closest_point(mesh, [centroid])
    # Within the pad's compression of the scan (the patch sits between the
    # undeformed sphere and the rigid surface).
    assert distance[0] < PRESS


@pytest.mark.parametrize("name", [n for n in objects.SIMULATED_OBJECT_NAMES
                                  if n != "can"])
def test_no_tip_touches_a_scanned_object_on_its_hull_beyond_its_scan(name):
    p_hull, n_hull, _, gap = deepest_dent(name)
    if gap < 2 * PRESS:
        pytest.skip(f"{name}: the hull is within {gap * 1e3:.1f} mm of the scan")
    assert contact_surfaces(name, p_hull + (TIP_RADIUS - PRESS) * n_hull) == []


def test_the_benchmark_reports_the_hull_standing_off_the_scan():
    result = touched_surface.run(["can", "003_cracker_box"])["objects"]
    # The can's collision cylinder is its own hull; the cracker box's scan
    # lies millimetres inside its hull.
    assert result["can"]["max_mm"] < 0.01
    assert result["003_cracker_box"]["max_mm"] > 4.0
    assert "| 003_cracker_box |" in touched_surface.table({"objects": result})


def test_the_benchmark_refuses_an_unknown_object(capsys):
    with pytest.raises(SystemExit) as exit_:
        touched_surface.main(["--objects", "mug"])
    assert exit_.value.code == 2
    assert "--objects must name simulated objects" in capsys.readouterr().err


@pytest.mark.parametrize("name", [n for n in objects.SIMULATED_OBJECT_NAMES
                                  if n != "can"])
def test_the_shipped_models_are_the_ones_ycb_sdf_makes(name):
    # models/objects/generate_ycb.py writes them; a stale one would collide
    # differently from what this module says.
    shipped = PROJECT_ROOT / "models" / "objects" / name / f"{name}.sdf"
    assert shipped.read_text() == objects.ycb_sdf(name, generate_ycb.mesh_uri(name))
