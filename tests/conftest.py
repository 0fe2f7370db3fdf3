import os

import pytest

from fusion_systems.paths import SHARED_DATA_DIR

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

needs_shared_data = pytest.mark.skipif(
    not (SHARED_DATA_DIR / "ycb").is_dir(),
    reason="../shared/data (YCB scans) not present")
