"""benchmarks/acquired_model_fit.py: one fit on the acquired model, with and
without each sample's own error and the contact normals."""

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
    for method in ("exact_samples", "model_errors", "normals_model_normal_errors"):
        assert rows[method]["median_translation_mm"] < 5.0
        assert rows[method]["rotation_worse_rate"] <= 1 / 6
    # The contact normals against the model's own, taken as the surface's
    # (some 11 degrees off on the acquired can): they turn the can about its
    # axis, which the side contacts cannot see (5.3 against 1.8 degrees in
    # these six trials); weighed by the model's normal error they do not.
    assert (rows["normals"]["median_rotation_deg"]
            > rows["normals_model_normal_errors"]["median_rotation_deg"] + 1.0)
    # Re-estimated over 80 samples (rectifier.normal_neighbours) the model's
    # normals turn it less (2.49 against 5.25 degrees here; 2.36 against
    # 3.02 over 50 trials).
    assert (rows["normals_80_neighbours"]["median_rotation_deg"]
            < rows["normals"]["median_rotation_deg"] - 1.0)
    assert "| can |" in benchmark.table(result)

