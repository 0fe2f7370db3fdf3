"""benchmarks/acquired_model_fit.py: one fit on the acquired model, with and
without each sample's own error."""

from conftest import load_module
from fusion_systems.paths import PROJECT_ROOT

benchmark = load_module(PROJECT_ROOT / "benchmarks" / "acquired_model_fit.py",
                        "acquired_model_fit")


def test_touch_takes_a_two_centimetre_start_to_millimetres_on_the_acquired_can():
    result = benchmark.run(["can"], trials=6, seed=0)
    rows = result["objects"]["can"]
    # Measured over 50 trials: 1.64 mm with the samples taken as exact, 1.87
    # mm with their own errors, from starts 2 cm off per axis along the
    # table; the axial turn stays where the start put it.
    for method in benchmark.METHODS:
        assert rows[method]["median_translation_mm"] < 5.0
        assert rows[method]["rotation_worse_rate"] <= 1 / 6
    assert "| can |" in benchmark.table(result)

