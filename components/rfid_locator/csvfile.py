"""Reading the CSV files of recorded reads and calibration measurements: the file and its header."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path


def csv_rows(path: Path, required: Sequence[str], error: type[Exception], expected: str) -> csv.DictReader:
    """The rows of the CSV file at `path` (an iterator of dicts), once its header has every column in
    `required`. Raises `error` naming the file when it cannot be read or lacks a column (`expected`
    describes the header the caller wants, optional columns included)."""
    try:
        text = path.read_text(encoding="utf-8-sig")  # -sig: a spreadsheet's byte-order mark is no header
    except OSError as err:
        raise error(f"{path}: cannot read: {err.strerror or err}") from err
    except UnicodeDecodeError as err:
        raise error(f"{path}: not a text (UTF-8) CSV file: {err.reason} at byte {err.start}") from err
    rows = csv.DictReader(text.splitlines())
    missing = [c for c in required if c not in (rows.fieldnames or [])]
    if missing:
        raise error(f"{path}: missing column(s) {missing} (header: {rows.fieldnames}; expected {expected})")
    return rows
