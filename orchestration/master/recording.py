"""Recording of a run's outputs, streamed to CSV as the run goes and (bounded) in memory.

Signals go to ``signals.csv`` (columns ``"time","component.variable",...``), the spatial
profiles (output arrays ``name[j]`` with many elements, e.g. the arm's ``gamma[0..N]``) to
``profiles.csv`` at their own interval, one column per profile holding its N+1 values separated
by spaces. Both are read by ``fmpy.util.read_csv``. Rows are flushed about every half second, so
whatever was recorded before a failure or an interruption is on disk, in whole rows: a write
that fails (a full disk) is cut back to the last complete row and ends the run with
:class:`RecordingWriteError`. In memory (the API's result) at most a given number of bytes of
rows are kept per table (:class:`KeptRows`): past it every 2nd, then 4th, ... row and the
last, so a run of any length needs bounded memory; the files have every row.
"""

from __future__ import annotations

import ctypes
import errno
import functools
import os
import re
import time as wallclock
from fnmatch import fnmatch
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from ..results.files import PROFILES_FILE, SIGNALS_FILE
from ..system.fmi3_description import is_fmi3
from .stepping import VALUE_KINDS, raw_function, value_kind

_ARRAY_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")
_FLUSH_SECONDS = 0.5
#: characters of rows collected at most before they are written (bounded memory, ~1 MB)
_FLUSH_CHARACTERS = 2 ** 20


def _quoted(text: str) -> str:
    return '"' + text.replace('"', '""') + '"'


#: the CSV cell of a recorded value by value kind (a String's value: its index in ``texts``)
_CELLS = {"Real": lambda value, texts: repr(value),
          "Integer": lambda value, texts: repr(int(value)),
          "Boolean": lambda value, texts: "1" if value else "0",
          "String": lambda value, texts: _quoted(texts[int(value)])}


def _selected(column: str, patterns) -> bool:
    return patterns is None or any(fnmatch(column, p) for p in patterns)


@functools.lru_cache(maxsize=256)
def _layout(md, component: str, patterns: tuple | None, min_profile: int):
    """(the recorded Real signals, the recorded profiles {base: [(index, name), ...]}, the
    recorded outputs of the other kinds {value kind: [name, ...]} in VALUE_KINDS order) of
    model description ``md`` (read once per file version, ``descriptions.read_description``) as
    ``component``: a Real output array of more than ``min_profile`` elements is a profile."""
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    others = {kind: [v.name for v in md.modelVariables
                     if v.causality == "output" and v.type != "Real" and value_kind(v) == kind
                     and _selected(f"{component}.{v.name}", patterns)]
              for kind in VALUE_KINDS if kind != "Real"}
    groups: dict[str, list[tuple[int, str]]] = {}
    for v in outputs if not is_fmi3(md) else ():  # an FMI 3.0 array: a column per element
        match = _ARRAY_ELEMENT.match(v.name)
        if match:
            groups.setdefault(match["base"], []).append((int(match["index"]), v.name))
    large = {base: sorted(items) for base, items in groups.items() if len(items) > min_profile}
    in_profile = {n for items in large.values() for _, n in items}
    profiles = {base: items for base, items in large.items()
                if _selected(f"{component}.{base}", patterns)}
    signals = [v.name for v in outputs
               if v.name not in in_profile and _selected(f"{component}.{v.name}", patterns)]
    return signals, profiles, {kind: names for kind, names in others.items() if names}


def records_profiles(descriptions: dict, patterns, min_profile: int) -> bool:
    """Whether a :class:`Recorder` of these blocks (component -> model description) with
    these ``patterns`` and ``min_profile`` records any profile."""
    patterns = None if patterns is None else tuple(patterns)
    return any(_layout(md, name, patterns, min_profile)[1] for name, md in descriptions.items())


class RecordingFailure(Exception):
    """Reading the recorded outputs of ``block`` failed (``cause``: the FMI call's error)."""

    def __init__(self, block, cause: Exception):
        super().__init__(f"{block.name}: {cause}")
        self.block, self.cause = block, cause


class _Reader:
    """Reads a fixed list of outputs of one value kind (``stepping.VALUE_KINDS``, default Real)
    of one block with one fmi2Get<Kind> call."""

    def __init__(self, block, names, kind: str = "Real"):
        self.block, self.n, self.names = block, len(names), list(names)
        self.value_kind = VALUE_KINDS[kind]
        self.vrs = (ctypes.c_uint * self.n)(*[block.variables[n].valueReference for n in names])
        self.values = (self.value_kind.c_type * self.n)()
        self._get = raw_function(block.fmu, self.value_kind.get)
        access = getattr(block, "batch_access", None)  # an FMI 3.0 block: its typed calls
        if access is not None:  # on float64 values for the numbers (``fmi3_block``)
            self._get = access("get", names)[1]
            if self.value_kind.numeric:
                self.values = (ctypes.c_double * self.n)()

    def read(self) -> list:
        """The values: Real and Integer as floats, a Boolean as 1.0 or 0.0, a String as str."""
        fmu, function = self.block.fmu, self.value_kind.get
        try:
            if self._get is None:
                getattr(fmu, function)(fmu.component, self.vrs, self.n, self.values)  # raises
            else:
                status = self._get(fmu.component, self.vrs, self.n, self.values)
                if status > 1:  # (an FMI 3.0 block's calls: the one that failed)
                    raise FMICallException(function=getattr(self._get, "failed", function),
                                           status=status)
        except Exception as error:
            raise RecordingFailure(self.block, error) from error
        code = self.value_kind.code
        if code == 0:
            return self.values[:]
        if code == 3:  # copied now: the FMU's pointers are valid only until its next call
            return [(v or b"").decode("utf-8", "replace") for v in self.values[:]]
        return [float(v != 0) if code == 2 else float(v) for v in self.values[:]]


class RecordingWriteError(Exception):
    """Writing the recorded CSV file ``path`` failed with ``cause`` (an OSError, e.g. ENOSPC:
    the disk is full); the file was cut back to its last complete row, ``rows`` rows."""

    def __init__(self, path: Path, cause: OSError, rows: int):
        what = ("the disk is full" if cause.errno == errno.ENOSPC
                else f"writing failed ({cause.strerror or cause})")
        super().__init__(f"{what}: cannot write {path}; it ends with its last complete row "
                         f"({rows} rows recorded there)")
        self.path, self.cause, self.rows = path, cause, rows


class _CsvStream:
    """A CSV file written in whole rows: the rows are collected and written together about
    every half second; a write that fails (a full disk) is cut back to the last whole row, so
    the file never ends with a torn one."""

    def __init__(self, path: Path, header: list[str]):
        self.path = path
        self.rows = 0           # data rows whole on disk
        self.size = 0           # bytes whole on disk
        self._pending = [",".join(f'"{h}"' for h in header) + "\n"]
        self._pending_characters = 0
        self._header_pending = True
        try:
            self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        except OSError as error:
            raise RecordingWriteError(path, error, 0) from error
        self.flush()
        self.last_flush = wallclock.perf_counter()

    def write(self, literals) -> None:
        """One row of ``literals`` (an iterable of the cells' text)."""
        self.write_rows([literals])

    def write_rows(self, rows) -> None:
        """Rows of literals, in order."""
        lines = [",".join(literals) + "\n" for literals in rows]
        self._pending += lines
        self._pending_characters += sum(map(len, lines))
        now = wallclock.perf_counter()
        if (now - self.last_flush > _FLUSH_SECONDS
                or self._pending_characters > _FLUSH_CHARACTERS):
            self.flush()
            self.last_flush = now

    def flush(self) -> None:
        """Write the collected rows; on an error cut the file back to its last whole row, close
        it and raise :class:`RecordingWriteError`."""
        if self._fd is None or not self._pending:
            return
        data = "".join(self._pending).encode()
        lines = len(self._pending)
        self._pending.clear()
        self._pending_characters = 0
        written = 0
        try:
            while written < len(data):
                written += os.write(self._fd, memoryview(data)[written:])
        except OSError as error:
            whole = data.rfind(b"\n", 0, written) + 1
            self._count(data[:whole].count(b"\n"), whole)
            self._cut()
            raise RecordingWriteError(self.path, error, self.rows) from None
        self._count(lines, len(data))

    def _count(self, lines: int, size: int) -> None:
        if self._header_pending and lines:
            self._header_pending, lines = False, lines - 1
        self.rows += lines
        self.size += size

    def _cut(self) -> None:
        fd, self._fd = self._fd, None
        try:
            os.ftruncate(fd, self.size)
        finally:
            os.close(fd)

    def close(self) -> None:
        """Write what is left and close the file (raises as :meth:`flush`)."""
        try:
            self.flush()
        finally:
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None


class KeptRows:
    """The rows of one recorded table kept in memory, at most ``limit`` bytes of them (None:
    all): while they fit, every row; when the next would not, every other kept row is dropped
    and from then on only every ``every``-th row recorded is kept (``every`` doubles each
    time), so the rows kept are those whose number (from 0) is a multiple of ``every``, plus
    always the last one recorded. The first time ``every`` grows a RuntimeWarning says so."""

    def __init__(self, width: int, limit: int | None, what: str):
        self.width, self.what = width, what
        self.capacity = None if limit is None else max(2, int(limit) // (8 * max(1, width)))
        self._every = 1
        self._recorded = 0       # rows recorded, those in _buffer not counted yet
        self._data = np.zeros((min(1024, self.capacity or 1024), width))
        self._kept = 0
        self._last: np.ndarray | None = None
        self._buffer: list = []  # rows recorded from Python, added in a block

    @property
    def recorded(self) -> int:
        """The rows recorded (kept or not)."""
        return self._recorded + len(self._buffer)

    @property
    def every(self) -> int:
        """Every how many-th row recorded is kept (1 while every row fits)."""
        self._flush_buffer()  # the buffered rows may not fit
        return self._every

    def add_row(self, row: list[float]) -> None:
        self._buffer.append(row)
        if len(self._buffer) >= 256:
            self._flush_buffer()

    def add_rows(self, rows: np.ndarray) -> None:
        self._flush_buffer()
        if len(rows):
            self._add(np.asarray(rows, dtype=np.float64).reshape(-1, self.width))

    def last_row(self) -> list[float]:
        if self._buffer:
            return list(self._buffer[-1])
        return self._last.tolist()  # Python floats

    def _flush_buffer(self) -> None:
        if self._buffer:
            rows, self._buffer = np.array(self._buffer, dtype=np.float64), []
            self._add(rows.reshape(-1, self.width))

    def _add(self, rows: np.ndarray) -> None:
        first = self._recorded
        self._recorded += len(rows)
        self._last = rows[-1].copy()
        while True:
            offset = (-first) % self._every  # the first of these whose number is a multiple
            taken = rows[offset::self._every]
            if self.capacity is None or self._kept + len(taken) <= self.capacity:
                break
            self._thin()
        needed = self._kept + len(taken)
        if needed > len(self._data):
            size = max(needed, 2 * len(self._data))
            grown = np.zeros((size if self.capacity is None else min(size, self.capacity),
                              self.width))
            grown[:self._kept] = self._data[:self._kept]
            self._data = grown
        self._data[self._kept:needed] = taken
        self._kept = needed

    def _thin(self) -> None:
        """Keep every other kept row (those whose number is a multiple of 2 * every)."""
        if self._every == 1:
            import warnings

            warnings.warn(f"the run records more {self.what} rows than the result keeps in "
                          f"memory ({self.capacity} rows): the result holds every 2nd, "
                          "4th, ... row and the last (result.signals_every, "
                          "result.profiles_every); the CSV files and the metrics have every row",
                          RuntimeWarning, stacklevel=2)
        half = self._data[:self._kept:2]
        self._kept = len(half)
        self._data[:self._kept] = half.copy()
        self._every *= 2

    def table(self) -> np.ndarray:
        """The kept rows (and the last one recorded) as one C-ordered float64 array."""
        self._flush_buffer()
        kept = self._data[:self._kept]
        if self._recorded and (self._recorded - 1) % self._every != 0:
            kept = np.concatenate([kept, self._last[None, :]])
        return np.ascontiguousarray(kept)


class Recorder:
    """Collects the recorded outputs of the blocks.

    blocks          component name -> master Block (with ``variables`` and ``fmu``)
    patterns        fnmatch patterns of ``component.variable`` to record (None: all outputs)
    min_profile     output arrays with more elements than this are profiles
    out_dir         folder for signals.csv / profiles.csv (None: memory only)
    keep_in_memory  bytes of rows kept in memory per table (:class:`KeptRows`; None: all)
    """

    def __init__(self, blocks: dict, patterns, min_profile: int, out_dir=None,
                 keep_in_memory: int | None = None):
        self.signal_columns: list[str] = []
        self.profile_columns: list[tuple[str, int]] = []   # (component.base, number of elements)
        self.positions: dict[str, np.ndarray] = {}
        #: the value kind of each signal column ("Real", "Integer", "Boolean", "String")
        self.signal_kinds: list[str] = []
        self._signal_readers, self._profile_readers = [], []
        for name, block in blocks.items():
            signals, profiles, others = _layout(block.md, name, None if patterns is None
                                                else tuple(patterns), min_profile)
            for kind, names in ([("Real", signals)] if signals else []) + list(others.items()):
                self._signal_readers.append(_Reader(block, names, kind))
                self.signal_columns += [f"{name}.{s}" for s in names]
                self.signal_kinds += [kind] * len(names)
            if profiles:
                names = [n for items in profiles.values() for _, n in items]
                self._profile_readers.append(_Reader(block, names))
                for base, items in profiles.items():
                    column = f"{name}.{base}"
                    self.profile_columns.append((column, len(items)))
                    self.positions[column] = np.array([i for i, _ in items])
        # the recorded rows [time, *values] kept in memory (bounded)
        self._signals = KeptRows(1 + len(self.signal_columns), keep_in_memory, "signal")
        self._profiles = KeptRows(1 + sum(n for _, n in self.profile_columns), keep_in_memory,
                                  "profile")
        # a recorded row holds a String as the index of its text in _texts (a row is numbers)
        self._texts: list[str] = []
        self._text_index: dict[str, int] = {}
        typed = any(kind != "Real" for kind in self.signal_kinds)
        self._cells = ([_CELLS[kind] for kind in self.signal_kinds] if typed else None)
        self._signal_csv = self._profile_csv = None
        if out_dir is not None:
            out_dir = Path(out_dir)
            out_dir.mkdir(parents=True, exist_ok=True)
            self._signal_csv = _CsvStream(out_dir / SIGNALS_FILE, ["time"] + self.signal_columns)
            if self.profile_columns:
                try:
                    self._profile_csv = _CsvStream(out_dir / PROFILES_FILE,
                                                   ["time"] + [c for c, _ in self.profile_columns])
                except RecordingWriteError:
                    self.close()  # the signals' file: no open file left behind
                    raise

    def record_signals(self, time: float) -> list[float]:
        """Record the signals at ``time``; returns the row [time, *signal_columns' values]."""
        row = [time]
        for reader in self._signal_readers:
            if reader.value_kind.numeric:
                row += reader.read()
            else:
                row += [self._text_number(text) for text in reader.read()]
        self._signals.add_row(row)
        if self._signal_csv is not None:
            self._signal_csv.write(map(repr, row) if self._cells is None else self._literals(row))
        return row

    @property
    def has_text(self) -> bool:
        """Whether a String output is recorded (read from Python only, not by the kernel)."""
        return "String" in self.signal_kinds

    def _text_number(self, text: str) -> float:
        number = self._text_index.get(text)
        if number is None:
            number = self._text_index[text] = len(self._texts)
            self._texts.append(text)
        return float(number)

    def _literals(self, row):
        """The CSV cells of a recorded row: a Real as repr, an Integer or Enumeration as an
        integer, a Boolean as 1 or 0, a String as its quoted text."""
        return [repr(row[0])] + [cell(value, self._texts)
                                 for cell, value in zip(self._cells, row[1:])]

    @property
    def rows(self) -> int:
        """The signal rows recorded."""
        return self._signals.recorded

    @property
    def signals_every(self) -> int:
        return self._signals.every

    @property
    def profiles_every(self) -> int:
        return self._profiles.every

    @property
    def signal_readers(self) -> list:
        """The fmi2GetReal reads of a signal row, in column order (after the time)."""
        return list(self._signal_readers)

    @property
    def profile_readers(self) -> list:
        """The fmi2GetReal reads of a profile row, in column order (after the time)."""
        return list(self._profile_readers)

    def last_signal_row(self) -> list[float]:
        """The last recorded signal row, [time, *signal_columns' values]."""
        return self._signals.last_row()

    def add_signal_rows(self, rows: np.ndarray) -> None:
        """Record rows read elsewhere (the compiled kernel: ``stepping.KernelRecording``), each
        [time, *signal_columns' values] as :meth:`record_signals` reads them."""
        self._signals.add_rows(rows)
        if self._signal_csv is not None:
            if self._cells is None:  # every column Real (the arm's runs): as it always was
                self._signal_csv.write_rows(map(repr, row) for row in rows.tolist())
            else:
                self._signal_csv.write_rows(self._literals(row) for row in rows.tolist())

    def add_profile_rows(self, rows: np.ndarray) -> None:
        """Record profile rows read elsewhere, each [time, *values] as :meth:`record_profiles`."""
        self._profiles.add_rows(rows)
        if self._profile_csv is not None:
            for row in rows.tolist():
                self._write_profile(row[0], row[1:])

    def record_profiles(self, time: float) -> None:
        if not self._profile_readers:
            return
        values = []
        for reader in self._profile_readers:
            values += reader.read()
        self._profiles.add_row([time, *values])
        if self._profile_csv is not None:
            self._write_profile(time, values)

    def _write_profile(self, time: float, values: list[float]) -> None:
        literals, start = [repr(time)], 0
        for _, n in self.profile_columns:
            literals.append(" ".join(map(repr, values[start:start + n])))
            start += n
        self._profile_csv.write(literals)

    def close(self) -> RecordingWriteError | None:
        """Close the CSV files; returns, rather than raises, the error of a last write that
        failed (a full disk), so that it never masks the error that ended the run."""
        first = None
        for stream in (self._signal_csv, self._profile_csv):
            if stream is not None:
                try:
                    stream.close()
                except RecordingWriteError as error:
                    first = first or error
        return first

    def arrays(self):
        """(signals, profiles, positions) as structured arrays (profiles None if none)."""
        table = self._signals.table()
        if not self.has_text:
            dtype = np.dtype([("time", np.float64)] + [(c, np.float64) for c in self.signal_columns])
            # every field is a float64: the rows as one 2-D array, viewed as records
            signals = table.view(dtype).reshape(-1)
        else:  # a String column holds its texts (object), the others float64 as always
            dtype = np.dtype([("time", np.float64)] + [
                (c, object if kind == "String" else np.float64)
                for c, kind in zip(self.signal_columns, self.signal_kinds)])
            signals = np.zeros(len(table), dtype=dtype)
            signals["time"] = table[:, 0]
            for i, (column, kind) in enumerate(zip(self.signal_columns, self.signal_kinds)):
                values = table[:, 1 + i]
                signals[column] = ([self._texts[int(v)] for v in values] if kind == "String"
                                   else values)
        profiles = None
        if self.profile_columns:
            pdtype = [("time", np.float64)] + [(c, np.float64, (n,)) for c, n in self.profile_columns]
            table = self._profiles.table()
            profiles = np.zeros(len(table), dtype=pdtype)
            profiles["time"] = table[:, 0]
            start = 1
            for column, n in self.profile_columns:
                profiles[column] = table[:, start:start + n]
                start += n
        return signals, profiles, self.positions
