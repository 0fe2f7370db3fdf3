"""Prints the Markdown tables README.md quotes, from the JSON ``make
results`` writes into a results directory (missing files are skipped).

    python benchmarks/results_tables.py results
"""

import argparse
import importlib.util
import json
import statistics
import sys
from pathlib import Path


def _cell(value, digits=2) -> str:
    missing = value is None or value != value  # None or NaN
    return "–" if missing else f"{value:.{digits}f}"


def _print_table(columns: list[str], rows: list[str]) -> None:
    """A Markdown table of ``rows`` (already "| ... |" lines), if any."""
    if not rows:
        return
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    print("\n".join(rows) + "\n")


def _load_summary(results: Path, name: str) -> dict | None:
    path = results / name / "summary.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _placed(summary: dict | None) -> str:
    """Where a run set the object down, or that it never did."""
    if summary is None:
        return "–"
    if summary.get("final_phase") == "failed":
        return f"failed ({summary['controller_status']})"
    return (f"{summary['placement_error_mm']} mm, "
            + ("success" if summary["success"] else "miss"))


def trial_table(results: Path) -> None:
    rows = []
    for name in ("default", "ideal", "arm_calibrated"):
        summary = _load_summary(results, name)
        if summary is None:
            continue
        for frame, label in (("hold", "W"), ("hold_in_palm", "palm")):
            for estimate in ("vision", "fused"):
                E = summary[frame][estimate] or {}
                rows.append(
                    f"| {summary['scenario']} | {label} | {estimate} | "
                    f"{_cell(E.get('median_translation_mm'))} | "
                    f"{_cell(E.get('max_translation_mm'))} | "
                    f"{_cell(E.get('median_rotation_deg'))} | "
                    f"{_cell(E.get('median_add_mm'))} | "
                    f"{_cell(E.get('median_add_s_mm'))} |")
        rows.append(f"| {summary['scenario']} | | placed | "
                    f"{summary['placement_error_mm']} mm from the target, "
                    f"success {summary['success']} | | | | |")
    _print_table(["scenario", "frame", "estimate", "median t (mm)",
                  "max t (mm)", "median r (deg)", "median ADD (mm)",
                  "median ADD-S (mm)"], rows)


def reality_gap_table(results: Path) -> None:
    path = results / "reality_gap.json"
    if not path.is_file():
        return
    record = json.loads(path.read_text())
    print(f"objects: {', '.join(record['objects'])}; "
          f"{record['trials_per_object']} seeds each\n")
    print("| condition | trials | estimate | median t (mm) | p90 t (mm) | "
          "median r (deg) | median ADD (mm) | median ADD-S (mm) | success |")
    print("|---|---|---|---|---|---|---|---|---|")
    for condition, C in record["conditions"].items():
        for estimate in ("vision_only", "fused"):
            E = C[estimate]
            print(f"| {condition} | {C['trials']} | {estimate} | "
                  f"{_cell(E['median_translation_mm'])} | "
                  f"{_cell(E['p90_translation_mm'])} | "
                  f"{_cell(E['median_rotation_deg'])} | "
                  f"{_cell(E['median_add_mm'])} | "
                  f"{_cell(E['median_add_s_mm'])} | "
                  f"{_cell(100 * E['success_rate'], 0)} % |")
    print()
    objects = record["objects"]
    print("Per object: median translation over the hold, fused / vision only "
          "(mm), and fused success\n")
    print("| condition | " + " | ".join(objects) + " |")
    print("|---|" + "---|" * len(objects))
    for condition, C in record["conditions"].items():
        cells = []
        for name in objects:
            P = C["per_object"][name]
            cells.append(f"{_cell(P['fused']['median_translation_mm'], 1)} / "
                         f"{_cell(P['vision_only']['median_translation_mm'], 1)}"
                         f" ({_cell(100 * P['fused']['success_rate'], 0)} %)")
        print(f"| {condition} | " + " | ".join(cells) + " |")
    print()


def _complete_seeds(trials: list[dict]) -> set[int]:
    """The seeds whose runs, fused and vision only, are both in ``trials``."""
    from fusion_systems.sweep import run_key

    runs = {run_key(t) for t in trials}
    return {seed for seed, _ in runs if {(seed, True), (seed, False)} <= runs}


def sweep_record(directory: Path, seeds: set[int] | None = None
                 ) -> tuple[dict | None, str]:
    """The sweep's ``sweep.json``; for a sweep stopped before its end (no
    sweep.json yet), :func:`sweep_summary` of the seeds whose runs, fused
    and vision only, are both in ``trials.jsonl``, and a note of how many
    of the sweep's seeds that is. With ``seeds``, the summary of those of
    them only (and a note naming them)."""
    from fusion_systems.sweep import (CONFIG_FILE, SUMMARY_FILE, TRIALS_FILE,
                                      read_trials, sweep_summary)

    if seeds is None and (directory / SUMMARY_FILE).is_file():
        return json.loads((directory / SUMMARY_FILE).read_text()), ""
    if not (directory / TRIALS_FILE).is_file():
        return None, ""
    trials = read_trials(directory / TRIALS_FILE)
    done = _complete_seeds(trials)
    if seeds is not None:
        done &= seeds
        note = f"seeds {min(done)}-{max(done)}, {len(done)} trials" if done else ""
    else:
        planned = json.loads((directory / CONFIG_FILE).read_text())["trials"]
        note = f"unfinished: {len(done)} of its {planned} seeds"
    if not done:
        return None, ""
    record = sweep_summary(sorted(
        (t for t in trials if int(t["seed"]) in done),
        key=lambda t: (int(t["seed"]), not t["rectifier"]["enabled"])))
    return record, note


def sweep_table(results: Path, name: str = "sweep", heading: str = "The sweep",
                seeds_of: str | None = None) -> None:
    """The sweep ``results/<name>``'s row; with ``seeds_of``, on the seeds
    the sweep ``results/<seeds_of>`` completed only."""
    seeds = None
    if seeds_of is not None:
        seeds = _complete_seeds(_trials_of(results / seeds_of))
        if not seeds:
            return
    record, note = sweep_record(results / name, seeds)
    if record is None:
        return
    if note or heading != "The sweep":
        print(f"{heading}{f' ({note})' if note else ''}:\n")
    hold = record["median_over_hold"]

    def success_rate(fused: bool) -> float:
        """Placed upright within the paper's 5 mm (a trial scored with a
        looser criterion is re-judged on its placement error)."""
        group = [t for t in record["trials"]
                 if t["rectifier"]["enabled"] == fused]
        return sum(bool(t["success"]) and t["placement_error_mm"] <= 5.0
                   for t in group) / len(group)

    print("| trials | success, fused | success, vision only | "
          "median t over the hold, fused / vision (mm) | "
          "median ADD-S over the hold, fused / vision (mm) | "
          "the same in the palm frame, t (mm) | ADD-S (mm) |")
    print("|---|---|---|---|---|---|---|")
    print(f"| {record['n_trials']} | "
          f"{_cell(100 * success_rate(True), 0)} % | "
          f"{_cell(100 * success_rate(False), 0)} % | "
          f"{_cell(hold['hold_fused_translation_mm'])} / "
          f"{_cell(hold['hold_vision_translation_mm'])} | "
          f"{_cell(hold['hold_fused_add_s_mm'])} / "
          f"{_cell(hold['hold_vision_add_s_mm'])} | "
          f"{_cell(hold['hold_in_palm_fused_translation_mm'])} / "
          f"{_cell(hold['hold_in_palm_vision_translation_mm'])} | "
          f"{_cell(hold['hold_in_palm_fused_add_s_mm'])} / "
          f"{_cell(hold['hold_in_palm_vision_add_s_mm'])} |\n")


def per_object_table(results: Path) -> None:
    """The sweep over the objects (``results/sweep_objects``): per object,
    ``sweep.json``'s ``per_object``."""
    record, note = sweep_record(results / "sweep_objects")
    if record is None:
        return
    print(f"The sweep over the objects{f' ({note})' if note else ''}:\n")
    print("| object | seeds | success fused | success vision only | "
          "translation over the hold, fused / vision (mm) | "
          "rotation over the hold, fused / vision (deg) | "
          "fused rotation worse by > 1° |")
    print("|---|---|---|---|---|---|---|")

    def percent(value):
        return "–" if value is None else f"{100 * value:.0f} %"

    for name, P in sorted(record["per_object"].items()):
        print(f"| {name} | {P['trials']} | {percent(P['success_rate_fused'])} | "
              f"{percent(P['success_rate_vision_only'])} | "
              f"{_cell(P['median_fused_translation_mm'], 1)} / "
              f"{_cell(P['median_vision_translation_mm'], 1)} | "
              f"{_cell(P['median_fused_rotation_deg'], 1)} / "
              f"{_cell(P['median_vision_rotation_deg'], 1)} | "
              f"{percent(P['rotation_worse_rate'])} |")
    print()


def _trials_of(directory: Path) -> list[dict]:
    from fusion_systems.sweep import TRIALS_FILE, read_trials

    path = directory / TRIALS_FILE
    return read_trials(path) if path.is_file() else []


def comparison_table(results: Path, other: str, heading: str,
                     plain_name: str = "sweep_objects") -> None:
    """A sweep (``results/<plain_name>``, the one over the objects by
    default) beside another of its settings (``results/<other>``), on the
    seeds both ran; per object and over all of them, ``per_object_summary``
    of each."""
    from fusion_systems.sweep import per_object_summary, run_key

    changed = _trials_of(results / other)
    plain = _trials_of(results / plain_name)
    both = {run_key(t) for t in changed} & {run_key(t) for t in plain}
    if not both:
        return

    def summary(trials):
        common = [t for t in trials if run_key(t) in both]
        return {**per_object_summary(common),
                **per_object_summary([{**t, "object": "all"} for t in common])}

    without, with_ = summary(plain), summary(changed)
    seeds = sorted({seed for seed, _ in both})
    print(f"{heading}: seeds {seeds[0]}-{seeds[-1]}, {plain_name} / "
          f"{other}:\n")
    print("| object | seeds | success fused | success vision only | "
          "fused translation over the hold (mm) | "
          "fused rotation over the hold (deg) | "
          "fused rotation worse by > 1° |")
    print("|---|---|---|---|---|---|---|")

    def percent(value):
        return "–" if value is None else f"{100 * value:.0f} %"

    for name in sorted(without, key=lambda n: (n == "all", n)):
        A, B = without[name], with_[name]
        print(f"| {name} | {A['trials']} | "
              f"{percent(A['success_rate_fused'])} / "
              f"{percent(B['success_rate_fused'])} | "
              f"{percent(A['success_rate_vision_only'])} / "
              f"{percent(B['success_rate_vision_only'])} | "
              f"{_cell(A['median_fused_translation_mm'], 1)} / "
              f"{_cell(B['median_fused_translation_mm'], 1)} | "
              f"{_cell(A['median_fused_rotation_deg'], 1)} / "
              f"{_cell(B['median_fused_rotation_deg'], 1)} | "
              f"{percent(A['rotation_worse_rate'])} / "
              f"{percent(B['rotation_worse_rate'])} |")
    print()


def switch_tables(results: Path, plain: str, changed: str, heading: str,
                  switch: str, settings: tuple[str, str]) -> None:
    """A switch's sweep (``results/<changed>``) against the sweep it changes
    (``results/<plain>``) on the seeds it ran: each one's row, then the
    per-object comparison."""
    for name, setting in zip((plain, changed), settings):
        sweep_table(results, name, f"{heading} ({switch} {setting})",
                    seeds_of=changed)
    comparison_table(results, changed,
                     f"{heading} ({switch} {settings[0]} / {settings[1]})", plain)


def benchmark_table(results: Path, name: str, heading: str) -> None:
    """The table of ``benchmarks/<name>.py``, from the JSON it wrote as
    ``results/<name>.json``."""
    path = results / f"{name}.json"
    if not path.is_file():
        return
    spec = importlib.util.spec_from_file_location(
        name, Path(__file__).with_name(f"{name}.py"))
    benchmark = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(benchmark)
    print(f"{heading} (benchmarks/{name}.py):\n")
    print(benchmark.table(json.loads(path.read_text())))
    print()


def tracking_table(results: Path) -> None:
    """README's tracking table: each tracking scenario's estimates, the
    filter with contact-only fits beside it."""
    rows = []
    for name in ("push", "slip", "regrip", "ideal_push", "push_arm_calibrated",
                 "slip_arm_calibrated", "push_vision_correlation",
                 "slip_vision_correlation",
                 "push_arm_calibrated_vision_correlation",
                 "slip_arm_calibrated_vision_correlation"):
        summary = _load_summary(results, name)
        if summary is None:
            continue
        runs = [("fused (filter)", summary, "fused")]
        other = _load_summary(results, f"{name}_contact_only_fits")
        if other is not None:
            runs.append(("fused, contact-only fits", other, "fused"))
        runs += [(label, runs[0][1], key) for label, key in (
            ("vision only", "vision_only"),
            ("touch only (the rectifier)", "touch_only"))]
        motion = runs[0][1]["in_hand_motion"] or {}
        for k, (label, summary, key) in enumerate(runs):
            T = summary["tracking"][key]
            recovery = ("never" if T["recovery_s"] is None
                        else f"{T['recovery_s']:.2f} s")
            head = (f"| {name} (placed {summary['placement_error_mm']} mm) | "
                    f"{motion.get('translation_mm')} mm, "
                    f"{motion.get('rotation_deg')}° |" if k == 0 else "| | |")
            rows.append(f"{head} {label} | "
                        f"{_cell(T['median_translation_mm'])} / "
                        f"{_cell(T['max_translation_mm'])} mm | "
                        f"{_cell(T['median_rotation_deg'], 1)} / "
                        f"{_cell(T['max_rotation_deg'], 1)}° | {recovery} |")
    _print_table(["scenario", "true in-hand motion", "estimate",
                  "median / max translation", "median / max rotation",
                  "recovery"], rows)


def _estimate(summary: dict | None, key: str) -> str:
    """An estimate's median / maximum translation and median rotation over
    the hold in W, or "–" where the run was not made."""
    if summary is None:
        return "–"
    T = summary["tracking"][key]
    return (f"{_cell(T['median_translation_mm'])} / "
            f"{_cell(T['max_translation_mm'], 1)} mm, "
            f"{_cell(T['median_rotation_deg'], 1)}°")


SEEDED_RUNS = ("push", "slip", "regrip", "push_seed1", "push_seed2",
               "slip_seed1")
# Push's push at 15 N (the Makefile's SHOVE), seeds 0-2.
SHOVE_RUNS = ("shove_seed0", "shove_seed1", "shove_seed2")


def seeds_table(results: Path) -> None:
    """README's table of the tracking runs over seeds: each estimate's
    median / maximum translation and median rotation over the hold, beside
    the same run with contact-only fits, with re-anchoring on agreeing
    recognitions (and how often each filter re-anchored), with tracks
    taken for their translation only, with the shape's measurements
    blind to the turn about the can's axis and with the palm's error as a
    filter state, and where the can was placed
    with the rectifier and with the filter driving."""

    def load(name):
        return _load_summary(results, name)

    def re_anchored(summary, key):
        if summary is None:
            return "–"
        return (f"{_estimate(summary, key)} "
                f"({summary['re_anchors'][key]} re-anchors)")

    rows = []
    for name in SEEDED_RUNS:
        summary = load(name)
        if summary is None:
            continue
        motion = summary["in_hand_motion"] or {}
        again = load(name + "_re_anchor")
        rows.append(
            f"| {name} | {motion.get('translation_mm')} mm, "
            f"{motion.get('rotation_deg')}° | {_estimate(summary, 'fused')} | "
            f"{_estimate(load(name + '_contact_only_fits'), 'fused')} | "
            f"{re_anchored(again, 'fused')} | "
            f"{_estimate(load(name + '_translation_tracks'), 'fused')} | "
            f"{_estimate(load(name + '_revolution'), 'fused')} | "
            f"{_estimate(load(name + '_palm_state'), 'fused')} | "
            f"{_estimate(summary, 'vision_only')} | "
            f"{re_anchored(again, 'vision_only')} | "
            f"{_estimate(load(name + '_translation_tracks'), 'vision_only')} | "
            f"{_estimate(load(name + '_revolution'), 'vision_only')} | "
            f"{_estimate(load(name + '_palm_state'), 'vision_only')} | "
            f"{_estimate(summary, 'touch_only')} | "
            f"{_placed(summary)} / {_placed(load(name + '_filter_drives'))} |")
    _print_table(["run", "true in-hand motion", "fused (filter)",
                  "fused, contact-only fits", "fused, re-anchoring",
                  "fused, tracks for translation only",
                  "fused, blind to the axial turn",
                  "fused, the palm's error a state", "vision only",
                  "vision only, re-anchoring",
                  "vision only, tracks for translation only",
                  "vision only, blind to the axial turn",
                  "vision only, the palm's error a state", "touch only",
                  "placed (rectifier / filter driving)"], rows)


def vision_table(results: Path) -> None:
    """README's vision table, from benchmarks/vision.py's JSON."""
    path = results / "vision.json"
    if not path.is_file():
        return
    record = json.loads(path.read_text())
    rows = []
    for condition, C in record["conditions"].items():
        details = record["details"][condition]
        for method, M in C["methods"].items():
            D = details["methods"][method]
            rows.append(
                f"| {condition} | {C['trials']} | {method} | "
                f"{M['recognition_rate']:.0%} | {M['wrong_object_rate']:.0%} | "
                f"{D['on_distractor_rate']:.0%} | "
                f"{_cell(M['median_translation_error_mm'])} | "
                f"{_cell(M['median_rotation_error_deg'], 1)} | "
                f"{_cell(D['median_centre_error_mm'], 1)} | "
                f"{_cell(M['median_time_ms'], 0)} | "
                f"{details['median_visible_fraction']:.2f} |")
    _print_table(["condition", "trials", "method", "recognised",
                  "wrong object", "on a distractor", "median t (mm)",
                  "median r (deg)", "median centre (mm)", "median ms",
                  "visible"], rows)
    print(f"calibration {record['calibration_error_mm']:.2f} mm / "
          f"{record['calibration_error_deg']:.2f}°; one-view Chamfer (mm): "
          + ", ".join(f"{k} {v:.2f}" for k, v in
                      record["acquisition_chamfer_mm"].items()) + "\n")


# benchmarks/vision.py's runs with other SIFT settings (Makefile): the JSON
# beside vision.json and what it changed.
VISION_VARIANTS = (
    ("vision.json", "as the paper"),
    ("vision_equalised.json", "brightness equalised"),
    ("vision_upsampled.json", "models' keypoints enlarged"),
    ("vision_equalised_upsampled.json", "both"),
)
# The runs that search for the target's models only, each adding one thing.
VISION_TARGET_ONLY = (
    ("vision_target_only.json", "both settings, target only"),
    ("vision_texture_check.json", "+ texture check"),
    ("vision_self_filter.json", "+ self-filter"),
)


def _vision_records(results: Path, runs) -> tuple[list, list]:
    """The runs' (label, record) found in ``results`` and every condition
    any of them holds, in order (a run may lack conditions others have)."""
    records = [(label, json.loads((results / name).read_text()))
               for name, label in runs if (results / name).is_file()]
    conditions = dict.fromkeys(c for _, record in records for c in record["conditions"])
    return records, list(conditions)


def _vision_rows(records, conditions, cells) -> list[str]:
    """A row per condition: ``cells(methods)`` of each run in turn (its
    ``methods`` of the condition, None where it lacks it)."""
    return ["| " + " | ".join([condition] + [
        cell for _, record in records
        for cell in cells(record["conditions"].get(condition, {}).get("methods"))]) + " |"
        for condition in conditions]


def _rate_and_error(M) -> str:
    return (f"{M['recognition_rate']:.0%} ({_cell(M['median_translation_error_mm'], 1)} mm, "
            f"{_cell(M['median_rotation_error_deg'], 1)}°)")


def vision_variants_table(results: Path) -> None:
    """README's table of what the SIFT settings change, per condition:
    recognition of SIFT and of combined (and combined's median error)
    under each of VISION_VARIANTS' runs ("–" where a run lacks the
    condition)."""
    records, conditions = _vision_records(results, VISION_VARIANTS)
    if len(records) < 2:
        return
    def cells(methods):
        if methods is None:
            return ["–", "–"]
        return [f"{methods['sift']['recognition_rate']:.0%}",
                _rate_and_error(methods["combined"])]
    rows = _vision_rows(records, conditions, cells)
    columns = ["condition"]
    for label, _ in records:
        columns += [f"sift, {label}", f"combined, {label}"]
    _print_table(columns, rows)


def vision_target_only_table(results: Path) -> None:
    """README's table of the runs that search for the target's models only
    (VISION_TARGET_ONLY): per condition and run, each method's recognition
    and median errors, and the wrong results' share."""
    records, conditions = _vision_records(results, VISION_TARGET_ONLY)
    if not records:
        return
    def cells(methods):
        if methods is None:
            return ["–"] * 4
        return ([_rate_and_error(methods[m]) for m in ("sift", "fpfh", "combined")]
                + [f"{methods['combined']['wrong_object_rate']:.0%}"])
    rows = _vision_rows(records, conditions, cells)
    columns = ["condition"]
    for label, _ in records:
        columns += [f"sift, {label}", "fpfh", "combined", "combined wrong"]
    _print_table(columns, rows)


def placement_table(results: Path) -> None:
    """README's table of where the tracking runs set the object down,
    planned from the estimate latched when transport began / from the one
    at the lowering (``controller: {place_from_latest: true}``), with the
    rectifier driving and with the filter driving."""
    rows = []
    for name in SEEDED_RUNS + SHOVE_RUNS:
        summary = _load_summary(results, name)
        if summary is None:
            continue
        motion = summary["in_hand_motion"] or {}
        rows.append(
            f"| {name} | {motion.get('translation_mm')} mm, "
            f"{motion.get('rotation_deg')}° | {_placed(summary)} / "
            f"{_placed(_load_summary(results, name + '_place_from_latest'))} | "
            f"{_placed(_load_summary(results, name + '_filter_drives'))} / "
            + _placed(_load_summary(
                results, name + "_filter_drives_place_from_latest")) + " |")
    _print_table(["run", "true in-hand motion (rectifier driving)",
                  "placed, rectifier driving (latched / latest)",
                  "placed, filter driving (latched / latest)"], rows)


def arm_calibration_table(results: Path, name: str = "sweep_arm_calibrated"
                          ) -> None:
    """What the arm's calibration left at the palm in each of the sweep's
    seeds (its fused and vision-only runs share the seed's session), and
    the median over them."""
    sessions = {int(t["seed"]): t["arm_calibration"]
                for t in _trials_of(results / name) if t.get("arm_calibration")}
    if not sessions:
        return
    keys = ("palm_error_before_mm", "palm_error_after_mm",
            "palm_rotation_before_deg", "palm_rotation_after_deg")
    rows = [f"| {seed} | {s['status']} | "
            + " | ".join(_cell(s[k], 2) for k in keys) + " |"
            for seed, s in sorted(sessions.items())]
    rows.append("| median | | " + " | ".join(
        _cell(statistics.median(s[k] for s in sessions.values()), 2)
        for k in keys) + " |")
    print(f"The arm's calibration in {name}, the palm over 50 held-out "
          "configurations:\n")
    _print_table(["seed", "status", "palm before (mm)", "palm after (mm)",
                  "palm before (deg)", "palm after (deg)"], rows)


# README, "Starting on agreeing recognitions": the runs with
# tracking.initiation_recognitions 3 and tracking.slip.full_window, each
# alone and together, beside the run without either.
INITIATION_RUNS = ("push", "slip", "regrip", "push_seed1", "push_seed2",
                   "slip_seed1", "push_arm_calibrated", "slip_arm_calibrated")
INITIATION_VARIANTS = (("", "neither"), ("_initiation", "initiation"),
                       ("_full_window", "full window"),
                       ("_initiation_full_window", "both"))


def initiation_table(results: Path) -> None:
    """Each tracking run's fused and vision-only filter (median / maximum
    translation and median rotation over the hold in W) without and with
    the belief started on agreeing recognitions and slip judged on
    established contacts; "–" where that run was not made."""

    rows = []
    for name in INITIATION_RUNS:
        summaries = [_load_summary(results, name + suffix)
                     for suffix, _ in INITIATION_VARIANTS]
        if summaries[0] is None:
            continue
        rows.append(f"| {name} | " + " | ".join(
            _estimate(s, key) for key in ("fused", "vision_only")
            for s in summaries) + " |")
    _print_table(["run"] + [f"{who}, {label}" for who in ("fused",
                                                          "vision only")
                            for _, label in INITIATION_VARIANTS], rows)


TURN_RUNS = ("push_arm_calibrated", "slip_arm_calibrated",
             "regrip_arm_calibrated", "push_seed1_arm_calibrated",
             "push_seed2_arm_calibrated", "slip_seed1_arm_calibrated",
             "push", "slip", "regrip")
# Each step makes one more measurement leave the can's turn about its axis
# to what sees it (README, "The turn the depth cannot see").
TURN_VARIANTS = (
    ("_initiation_full_window", "both"),
    ("_initiation_full_window_revolution", "+ shape blind to the turn"),
    ("_initiation_full_window_revolution_features",
     "+ recognitions' depth blind to it"),
    ("_initiation_full_window_revolution_features_icp",
     "+ recognitions' ICP keeps the features' turn"),
    ("_initiation_full_window_revolution_features_icp_tracks",
     "+ tracks from recognitions keep it"))


# The runs with every turn switch, as the palm pose their estimate rides on
# is taken fresh and read by an arm's encoders (README, "The palm pose the
# estimate rides on").
PALM_RUNS = ("push_arm_calibrated", "slip_arm_calibrated",
             "regrip_arm_calibrated", "push_seed1_arm_calibrated",
             "slip_seed1_arm_calibrated", "push", "slip", "regrip")
PALM_VARIANTS = (
    ("", "every turn switch"),
    ("_latest_palm", "+ latest palm pose"),
    ("_arm_encoders", "+ arm's encoders"),
    ("_latest_palm_arm_encoders", "+ both"))
_EVERY_TURN_SWITCH = "_initiation_full_window_revolution_features_icp_tracks"


def _variant_rows(results: Path, runs, variants) -> list[str]:
    """Per run with two or more of ``variants`` (suffix, label) made: per
    estimate the median / maximum translation and median rotation over the
    hold in W, the fused maximum rotation and recovery, and where the can
    was set down."""
    rows = []
    for name in runs:
        made = [(label, summary) for suffix, label in variants
                if (summary := _load_summary(results, name + suffix))]
        if len(made) < 2:
            continue
        for label, summary in made:
            fused = summary["tracking"]["fused"]
            recovery = ("never" if fused["recovery_s"] is None
                        else f"{fused['recovery_s']:.2f} s")
            rows.append(f"| {name} | {label} | " + " | ".join(
                _estimate(summary, key)
                for key in ("fused", "vision_only", "touch_only"))
                + f" | {_cell(fused['max_rotation_deg'], 1)}° | {recovery} | "
                f"{_placed(summary)} |")
    return rows


_VARIANT_HEADER = ["run", "measurements", "fused", "vision only",
                   "touch only", "fused max rotation", "fused recovery",
                   "placed"]


def palm_table(results: Path) -> None:
    """The arm-calibrated tracking runs with every turn switch, with the
    filter's pose in W carried through the latest palm pose, with the arm's
    encoders an arm's, and both (columns as :func:`turn_table`'s)."""
    _print_table(_VARIANT_HEADER, _variant_rows(
        results, PALM_RUNS,
        [(_EVERY_TURN_SWITCH + suffix, label)
         for suffix, label in PALM_VARIANTS]))


def held_error_table(results: Path) -> None:
    """Each ``held_error_<run>.json`` (benchmarks/held_error.py): the
    median / 90th percentile of each share of the held estimate's error."""
    rows = []
    for path in sorted(results.glob("held_error_*.json")):
        shares = json.loads(path.read_text())
        rows.append(f"| {path.stem[len('held_error_'):]} | " + " | ".join(
            "-" if shares[key] is None
            else f"{shares[key]['median']:.2f} / {shares[key]['p90']:.2f}"
            for key in ("world_mm", "palm_mm", "palm_step_mm", "in_palm_mm",
                        "late_mm")) + f" | {shares['speed_mm_s']['median']:.0f} |")
    _print_table(["run", "in W (mm)", "palm pose (mm)", "palm step (mm)",
                  "in the palm (mm)", "output's palm late (mm)",
                  "median speed (mm/s)"], rows)


def turn_table(results: Path) -> None:
    """The arm-calibrated tracking runs with the belief started on agreeing
    recognitions and slip on established contacts, as each measurement
    that cannot see the can's turn about its axis is made to leave it:
    per estimate the median / maximum translation and median rotation over
    the hold in W, the fused maximum rotation and recovery, and where the
    can was set down. A run without any switch's variant is left out."""
    _print_table(_VARIANT_HEADER,
                 _variant_rows(results, TURN_RUNS, TURN_VARIANTS))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", type=Path)
    args = parser.parse_args(argv)
    if not args.results.is_dir():
        parser.error(f"{args.results} is not a directory")
    trial_table(args.results)
    tracking_table(args.results)
    seeds_table(args.results)
    initiation_table(args.results)
    turn_table(args.results)
    palm_table(args.results)
    held_error_table(args.results)
    placement_table(args.results)
    vision_table(args.results)
    vision_variants_table(args.results)
    vision_target_only_table(args.results)
    reality_gap_table(args.results)
    sweep_table(args.results)
    per_object_table(args.results)
    comparison_table(args.results, "sweep_objects_probe",
                     "Active touch (without / with the probe)")
    comparison_table(args.results, "sweep_objects_model_sigma",
                     "The model's own error in the fit (model_sigma 0 / 0.8 mm)")
    benchmark_table(args.results, "touched_surface",
                    "How far each scanned object's hull stands off its scan")
    benchmark_table(args.results, "acquisition_error", "Where a one-view model is wrong")
    benchmark_table(args.results, "acquired_model_fit",
                    "One fit on the acquired model")
    comparison_table(args.results, "sweep_objects_model_errors",
                     "Each sample's own error in the fit (model_errors off / on)")
    comparison_table(args.results, "sweep_objects_model_normal_errors",
                     "The model's normals in the fit (model_normal_errors off / on)")
    comparison_table(args.results, "sweep_objects_both_model_errors",
                     "The model's normals in the fit (both switches off / on)")
    comparison_table(args.results, "sweep_revolution",
                     "The can's axial turn left to vision "
                     "(revolution_turn_from_prior off / on)", "sweep")
    comparison_table(args.results, "sweep8_sift_settings",
                     "The SIFT settings (off / on)", "sweep8")
    comparison_table(args.results, "sweep_place_from_latest",
                     "Placing from the latest estimate "
                     "(place_from_latest off / on)", "sweep")
    for name, setting in (("sweep", "off"), ("sweep_arm_calibrated", "on")):
        sweep_table(args.results, name, "The arm calibrated against the camera "
                    f"(arm_calibration {setting})", seeds_of="sweep_arm_calibrated")
    arm_calibration_table(args.results)
    switch_tables(args.results, "sweep_arm_calibrated", "sweep_normal_neighbours",
                  "The fits' normals over 80 samples", "normal_neighbours", ("0", "80"))
    switch_tables(args.results, "sweep_normal_neighbours",
                  "sweep_contact_side_check_seeds25", "A fit on the tips' side",
                  "contact_side_check", ("off", "on"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
