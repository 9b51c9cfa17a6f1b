"""The sweep's results table (``results.csv``): one row per (point, system), appended and
flushed as runs finish, read back for resuming (only complete rows count), rewritten in point
order at the end."""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

from ..files.atomic import atomic_path

RESULTS_FILE = "results.csv"
#: columns of every row before the parameter values and after them (then the metrics)
ID_COLUMNS = ("point_id", "index", "system")
STATUS_COLUMNS = ("status", "error", "error_block", "error_time_s")
#: the statuses of a finished run's row (a run that did not finish gets no row); a failed or
#: diverged point counts as done (--retry-failed reruns both), a diverged one left the envelope
#: (orchestration.master.envelope)
STATUSES = ("ok", "failed", "diverged")
#: the statuses whose rows carry the run's metrics
STATUSES_WITH_METRICS = ("ok",)
#: metrics that depend on the machine, not on the point (left out when tables are compared)
TIMING_COLUMNS = ("wall_time_s", "real_time_factor")


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def metric_columns(header: list[str]) -> list[str]:
    """The metric columns of a table's header: those after the status columns."""
    if STATUS_COLUMNS[-1] not in header:
        return []
    return header[header.index(STATUS_COLUMNS[-1]) + 1:]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _is_complete(row: dict, metrics: list[str]) -> bool:
    """Whether a row read back is a whole finished run's: every column present (a torn line
    has fewer), a point id, a known status and, for a status with metrics, at least one
    metric and every metric given a number (the metrics of another system may be empty)."""
    if None in row or None in row.values() or not row.get("point_id"):
        return False
    if row.get("status") not in STATUSES:
        return False
    if row["status"] not in STATUSES_WITH_METRICS:
        return True
    values = [row[m] for m in metrics if row[m] != ""]
    return bool(values) and all(_is_number(v) for v in values)


class ResultsTable:
    """The results CSV: read at start (for resuming), appended row by row (flushed and synced),
    rewritten when a row brings new columns and, at the end, in point order."""

    def __init__(self, path: Path | str, leading: list[str], repair: bool = True):
        """``repair``: rewrite the file without its torn or malformed lines (only by the
        holder of the output folder: a reader must not rewrite a table being appended to)."""
        self.path = Path(path)
        self.columns: list[str] = list(leading)
        self.rows: dict[str, dict[str, str]] = {}  # point_id -> row (strings, as on disk)
        self._dirty = False
        if self.path.is_file():
            self._load(repair)

    def _load(self, repair: bool) -> None:
        with open(self.path, newline="") as handle:
            text = handle.read()
        if text and not text.endswith("\n"):  # a row cut short by a kill: drop it
            text = text[: text.rfind("\n") + 1]
            self._dirty = True
        reader = csv.DictReader(io.StringIO(text, newline=""))
        header = reader.fieldnames or []
        metrics = metric_columns(header)
        for row in reader:
            if not _is_complete(row, metrics):
                self._dirty = True  # a torn or malformed line: run again, not kept
                continue
            self.rows[row["point_id"]] = row
        self.columns = list(dict.fromkeys([*self.columns, *header]))
        if self._dirty and repair:
            self.rewrite(list(self.rows.values()))

    def done(self, retry_failed: bool = False) -> set[str]:
        return {pid for pid, row in self.rows.items()
                if row["status"] == "ok" or (row["status"] in STATUSES and not retry_failed)}

    def append(self, row: dict) -> None:
        row = {k: _cell(v) for k, v in row.items()}
        new = [k for k in row if k not in self.columns]
        replacing = row["point_id"] in self.rows
        self.rows[row["point_id"]] = row
        if new or replacing or not self.path.is_file():
            self.columns += new
            self.rewrite(list(self.rows.values()))
            return
        line = io.StringIO(newline="")
        csv.DictWriter(line, self.columns, lineterminator="\n").writerow(row)
        data = line.getvalue().encode()
        # one write of the whole line: a kill leaves at most a torn last line (no newline)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        try:
            written = os.write(fd, data)
            if written < len(data):  # only on a full disk or a signal; the rest follows
                os.write(fd, data[written:])
            os.fsync(fd)
        finally:
            os.close(fd)

    def rewrite(self, rows: list[dict]) -> None:
        """Replace the file atomically with ``rows`` (every column of the table)."""
        with atomic_path(self.path) as partial, open(partial, "w", newline="") as handle:
            writer = csv.DictWriter(handle, self.columns, restval="", lineterminator="\n")
            writer.writeheader()
            for row in rows:
                writer.writerow({k: row.get(k, "") for k in self.columns})

    def finalize(self, tasks: list) -> int:
        """Rewrite in the point order of ``tasks`` (the SPEC's :class:`~.points.Task` list; index
        refreshed); rows of points that are not in this SPEC are kept after them. Returns how
        many such rows there are."""
        order = {t.point_id: (t.index, position) for position, t in enumerate(tasks)}
        current = [dict(self.rows[pid], index=str(order[pid][0]))
                   for pid in sorted(order, key=order.get) if pid in self.rows]
        others = [row for pid, row in self.rows.items() if pid not in order]
        for row in current:
            self.rows[row["point_id"]] = row
        self.rewrite(current + others)
        return len(others)


def read_table(path: Path | str) -> list[dict]:
    """A results table as a list of dicts: numbers as floats, empty cells as None."""
    rows = []
    with open(path, newline="") as handle:
        for row in csv.DictReader(handle):
            converted = {}
            for key, text in row.items():
                if text == "" or text is None:
                    converted[key] = None
                elif key in ("point_id", "system", "status", "error", "error_block"):
                    converted[key] = text
                else:
                    try:
                        converted[key] = float(text) if key != "index" else int(text)
                    except ValueError:
                        converted[key] = text
            rows.append(converted)
    return rows
