"""The sweep's progress bar (tqdm on stderr): runs done, ok / failed / diverged, points per
minute."""

from __future__ import annotations

import sys
import time


class _Progress:
    def __init__(self, total: int, skipped: int, name: str, enabled: bool):
        self.ok = self.failed = self.diverged = 0
        self.start = time.perf_counter()
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="pt", desc=name, dynamic_ncols=True, file=sys.stderr,
                            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} "
                                       "[{elapsed}<{remaining}{postfix}]")
            if skipped:
                self.bar.write(f"{name}: {skipped} run(s) already in the table, skipped",
                               file=sys.stderr)
            self._postfix()

    def _postfix(self):
        elapsed = time.perf_counter() - self.start
        rate = (self.ok + self.failed + self.diverged) / elapsed * 60 if elapsed > 0 else 0.0
        self.bar.set_postfix_str(f"ok={self.ok} failed={self.failed} diverged={self.diverged} "
                                 f"{rate:.1f} pt/min",
                                 refresh=False)

    def update(self, row: dict):
        if row["status"] == "ok":
            self.ok += 1
        elif row["status"] == "diverged":
            self.diverged += 1
        else:
            self.failed += 1
        if self.bar is not None:
            self._postfix()
            self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()

