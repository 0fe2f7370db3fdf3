"""Command-line checks the benchmarks share: a bad argument is one line
from ``parser.error`` (status 2) before any work starts."""

import argparse
import json
import os


def object_names(parser: argparse.ArgumentParser, text: str, allowed, what: str) -> list[str]:
    """The comma-separated ``--objects`` list, each one of ``allowed``."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in allowed]
    if unknown or not names:
        parser.error(f"--objects must name {what} {list(allowed)}, got {unknown or text!r}")
    return names


def check_json_path(parser: argparse.ArgumentParser, path: str | None) -> None:
    """``--json``'s folder exists (or there is no ``--json``)."""
    if path and not os.path.isdir(os.path.dirname(os.path.abspath(path))):
        parser.error(f"--json {path}: its folder does not exist")


def report(table: str, result: dict, path: str | None) -> None:
    """Prints the table and writes the result as JSON to ``path``, if any."""
    print(table)
    if path:
        with open(path, "w") as f:
            json.dump(result, f, indent=2)
        print(f"wrote {path}")
