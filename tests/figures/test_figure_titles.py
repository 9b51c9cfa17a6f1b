"""Figure titles are never clipped: a title wider than its figure (a run label with many
overrides) is wrapped at spaces when the figure is saved (figures/common.py, fit_titles), and
the figure laid out again. Independent expectation: matplotlib's own extents of the drawn
titles, inside the figure's box, and the title's words unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from orchestration.figures.common import _save
from orchestration.figures.signals import angle_figure
from orchestration.results.label import run_label

# what `run paper --set ... --replace ... --step ...` puts before every title
LONG_LABEL = str(run_label("paper", default_step=1e-3, system_stop_time=10.0, set=[
    "actuator.tip_force_effectiveness=0.1", "actuator.hub_torque_right_crossing=0.6",
    "controller.k1=80", "controller.qhat_initial[3]=3.333", "plant.M=2.5"], step=5e-4))


def _signals(n: int = 50) -> np.ndarray:
    signals = np.zeros(n, dtype=[("time", float), ("plant.theta", float)])
    signals["time"] = np.linspace(0.0, 1.0, n)
    signals["plant.theta"] = 1.0 + 0.1 * np.exp(-signals["time"])
    return signals


def _titles_at_save(figure, path):
    """The figure's non-empty titles as drawn when _save writes it: (text, extent)."""
    seen = []
    write = figure.savefig

    def recording_savefig(*args, **kwargs):
        renderer = figure.canvas.get_renderer()
        for ax in figure.axes:
            if ax.title.get_text():
                seen.append((ax.title.get_text(), ax.title.get_window_extent(renderer),
                             figure.bbox))
        return write(*args, **kwargs)

    figure.savefig = recording_savefig
    _save(figure, path)
    return seen


def test_a_long_run_label_is_wrapped_inside_the_figure(tmp_path):
    title = f"{LONG_LABEL}: hub angle"
    assert len(LONG_LABEL) > 150  # wider than the figure at the title's font size
    seen = _titles_at_save(angle_figure(_signals(), title=title), tmp_path / "angle.png")
    (text, extent, box), = seen
    assert text.count("\n") >= 1 and text.replace("\n", " ") == title
    assert box.x0 <= extent.x0 and extent.x1 <= box.x1
    assert box.y0 <= extent.y0 and extent.y1 <= box.y1  # the lines it took fit too
    assert (tmp_path / "angle.png").stat().st_size > 0


def test_a_short_title_is_left_as_it_is(tmp_path):
    seen = _titles_at_save(angle_figure(_signals(), title="paper: hub angle"),
                           tmp_path / "angle.png")
    assert [text for text, _, _ in seen] == ["paper: hub angle"]
