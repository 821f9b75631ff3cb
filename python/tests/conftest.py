"""Shared fixtures: the repository, the `sweep-gpu` binary the Python results are compared
with, and a way to run it."""

import csv
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def cli() -> Path:
    """The command-line binary built from the same tree (`SWEEP_GPU_BIN`, or cargo's debug build,
    which `cargo test` leaves behind)."""
    path = Path(os.environ.get("SWEEP_GPU_BIN", ROOT / "target" / "debug" / "sweep-gpu"))
    if not path.is_file():
        pytest.fail(f"no sweep-gpu binary at {path}: run `cargo build` (or set SWEEP_GPU_BIN)")
    return path


@pytest.fixture(scope="session")
def run_cli(cli):
    """Runs `sweep-gpu ARGS...` from the repository root; returns the CompletedProcess."""

    def go(*args, check=True):
        done = subprocess.run([str(cli), *map(str, args)], cwd=ROOT, capture_output=True, text=True)
        if check and done.returncode != 0:
            raise AssertionError(f"sweep-gpu {' '.join(map(str, args))} failed ({done.returncode}):\n{done.stderr}")
        return done

    return go


def read_csv_text(path) -> dict:
    """A CSV file as {column: [field text, ...]}: the command line's text, for comparisons
    that parse each field with Python's own (exact, round-trip) `float`."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return {name: [r[i] for r in body] for i, name in enumerate(header)}


@pytest.fixture(scope="session")
def read_csv():
    return read_csv_text
