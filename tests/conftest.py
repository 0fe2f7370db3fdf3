import importlib.util
import os
import sys

import numpy as np
import pytest

from fusion_systems.paths import shared_data_dir

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")


def _has_shared_data() -> bool:
    try:
        return (shared_data_dir() / "ycb").is_dir()
    except FileNotFoundError:
        return False


needs_shared_data = pytest.mark.skipif(
    not _has_shared_data(), reason="../shared/data (YCB scans) not present")


def load_module(path, name: str):
    """Imports a script that is not part of the package (a benchmark, a
    scenario script) as module ``name``."""
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def assert_one_line_error(main, argv, named: str, capsys) -> None:
    """A script's ``main(argv)`` refuses bad input with status 2 and one
    line (no traceback) that names ``named``."""
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert named in error and "Traceback" not in error


def box_model(n=20000, sides=(0.06, 0.04, 0.10), seed=0):
    """Samples of a box (six planar faces) centred on O, and their normals."""
    rng = np.random.default_rng(seed)
    half = np.array(sides) / 2
    areas = np.array([sides[1] * sides[2], sides[0] * sides[2], sides[0] * sides[1]])
    axis = rng.choice(3, n, p=areas / areas.sum())
    sign = rng.choice([-1.0, 1.0], n)
    points = rng.uniform(-half, half, (n, 3))
    points[np.arange(n), axis] = sign * half[axis]
    normals = np.zeros((n, 3))
    normals[np.arange(n), axis] = sign
    return points, normals
