import os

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
