"""Generates the checkerboard's assets (checkerboard.png, .obj, .mtl, .sdf)
from ``fusion_systems.objects.CHECKERBOARD``.

Run from the repository root:
``python models/checkerboard/generate_checkerboard.py``.
The board frame is documented in ``fusion_systems.objects.Checkerboard``: the
origin at the printed face's centre, +x along the long side, +z out of the
face. The image's top edge is the board's +y edge, its left edge the -x edge.
"""

from pathlib import Path

import cv2
import numpy as np

from fusion_systems.objects import CHECKERBOARD

HERE = Path(__file__).resolve().parent
PIXELS_PER_SQUARE = 64


def make_image() -> np.ndarray:
    """Black and white squares inside a white border one square wide; the
    top-left square of the pattern is black."""
    cols, rows = CHECKERBOARD.pattern_size
    squares_x, squares_y = cols + 1, rows + 1
    j, i = np.mgrid[0:squares_y, 0:squares_x]
    pattern = np.where((i + j) % 2 == 0, 0, 255).astype(np.uint8)
    image = np.full((squares_y + 2, squares_x + 2), 255, np.uint8)
    image[1:-1, 1:-1] = pattern
    image = np.kron(image, np.ones((PIXELS_PER_SQUARE,) * 2, np.uint8))
    return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)


def main() -> None:
    cv2.imwrite(str(HERE / "checkerboard.png"), make_image())
    (HERE / "checkerboard.mtl").write_text(
        "newmtl checkerboard\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\n"
        "map_Kd checkerboard.png\n")
    half_x, half_y = (s / 2 for s in CHECKERBOARD.board_size)
    # One quad facing +z; texture v = 1 (the image's top) at +y.
    (HERE / "checkerboard.obj").write_text(
        "# Checkerboard; made by generate_checkerboard.py\n"
        "mtllib checkerboard.mtl\nusemtl checkerboard\n"
        f"v {-half_x} {-half_y} 0\nv {half_x} {-half_y} 0\n"
        f"v {half_x} {half_y} 0\nv {-half_x} {half_y} 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n"
        "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
    (HERE / "checkerboard.sdf").write_text(f"""<?xml version="1.0"?>
<!-- The calibration checkerboard, {CHECKERBOARD.pattern_size} inner corners of
     {CHECKERBOARD.square_size} m squares; visual only. Frame: the printed
     face's centre, +z out of it. Made by generate_checkerboard.py. -->
<sdf version="1.9">
  <model name="checkerboard">
    <link name="checkerboard">
      <visual name="checkerboard_visual">
        <geometry>
          <mesh><uri>package://fusion_systems/checkerboard/checkerboard.obj</uri></mesh>
        </geometry>
      </visual>
    </link>
  </model>
</sdf>
""")


if __name__ == "__main__":
    main()
