"""Writes models/objects/<ycb id>/<ycb id>.sdf (``objects.ycb_sdf``) for
each scanned YCB object shipped in models/ycb, its meshes at
package://fusion_systems/ycb/<id>/.

    python models/objects/generate_ycb.py
"""

from pathlib import Path

from fusion_systems import objects

HERE = Path(__file__).parent


def mesh_uri(name: str) -> str:
    """The scan's package URL, as the shipped SDFormat files name it."""
    return f"package://fusion_systems/ycb/{name}/textured.obj"


def write_sdf(name: str) -> Path:
    path = HERE / name / f"{name}.sdf"
    path.parent.mkdir(exist_ok=True)
    path.write_text(objects.ycb_sdf(name, mesh_uri(name)))
    return path


if __name__ == "__main__":
    for name in objects.SIMULATED_OBJECT_NAMES:
        if name != "can":
            print(write_sdf(name))
