"""Tests of orchestration.figures on synthetic runs (no FMU, no file from a real run)."""

from __future__ import annotations

import math
import struct
from pathlib import Path
from types import SimpleNamespace

import matplotlib
import matplotlib.image
import matplotlib.pyplot as plt
import numpy as np
import pytest

from fmus.interface import CHANNEL_NAMES
from orchestration import figures
from orchestration.figures import common, runs, surfaces  # noqa: F401  (figures.<module>.name)

THETA_D = math.pi / 3
SLOPES = (1.0, 1.5, 2.0)        # v_i = slope_i * u_i (a stand-in for the backlash)
REMAINING = (0.2, 0.5, 0.3)     # effectiveness after the failure at 1 s
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


# ----------------------------------------------------------------------------------- data

def make_signals(n=401, t_end=4.0, actuator=True, components=("arm", "ftc", "act"),
                 start_peak=None):
    """A synthetic run; component names deliberately not plant/controller/actuator."""
    plant, controller, act = components
    t = np.linspace(0.0, t_end, n)
    theta = THETA_D + 0.1 * np.exp(-t) * np.cos(3 * t)
    columns = {"time": t, f"{plant}.theta": theta,
               f"{plant}.gamma_tip": 0.5 * np.exp(-t), f"{plant}.alpha_tip": -0.25 * np.exp(-2 * t),
               f"{plant}.energy": np.exp(-t)}
    if actuator:
        for i, name in enumerate(CHANNEL_NAMES):
            u = (i + 1) * np.sin((i + 2) * t)
            if start_peak is not None:
                u[0] = start_peak
            v = SLOPES[i] * u
            eff = np.where(t >= 1.0, REMAINING[i], 1.0)
            columns[f"{controller}.{name}_command"] = u
            columns[f"{act}.{name}_ideal"] = v
            columns[f"{act}.{name}"] = eff * v
            columns[f"{act}.effectiveness[{i + 1}]"] = eff
            columns[f"{controller}.qhat[{i + 1}]"] = 1.0 + (i + 1) * 0.1 * t
            columns[f"{controller}.Qhat[{i + 1}]"] = (i + 1) * 1e-3 * np.sqrt(t)
        columns[f"{plant}.boundary_power"] = -np.exp(-t)
    array = np.zeros(n, dtype=[(k, "f8") for k in columns])
    for k, v in columns.items():
        array[k] = v
    return array


def gamma_exact(t, p):
    return np.outer(np.exp(-t) * np.cos(2 * np.pi * t), p / 2.0)


def alpha_exact(t, p):
    return np.outer(1.0 + t, np.sin(np.pi * p))


def make_profiles(rows=501, points=41, t_end=5.0, length=1.0, component="beam"):
    t = np.linspace(0.0, t_end, rows)
    p = np.linspace(0.0, length, points)
    array = np.zeros(rows, dtype=[("time", "f8"), (f"{component}.gamma", "f8", (points,)),
                                  (f"{component}.alpha", "f8", (points,))])
    array["time"] = t
    array[f"{component}.gamma"] = gamma_exact(t, p)
    array[f"{component}.alpha"] = alpha_exact(t, p)
    return array


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def assert_good_png(path: Path):
    width, height = png_size(path)
    assert width > 300 and height > 250
    assert path.stat().st_size > 15_000          # a real plot, not a blank canvas
    pixels = matplotlib.image.imread(path)
    assert pixels.std() > 0.05                   # not uniform


@pytest.fixture(autouse=True)
def no_open_figures():
    plt.close("all")
    yield
    assert plt.get_fignums() == [], "a figure stayed open in pyplot"


def line_by_label(ax, label):
    matches = [line for line in ax.get_lines() if line.get_label() == label]
    assert len(matches) == 1, f"{label!r} not found among {[l.get_label() for l in ax.get_lines()]}"
    return matches[0]


# ----------------------------------------------------------------------------------- columns

def test_find_column_by_variable_name_not_component():
    signals = make_signals(components=("arm", "ftc", "act"))
    assert figures.find_column(signals, "theta") == "arm.theta"
    assert figures.find_column(signals, "tip_force_command") == "ftc.tip_force_command"
    assert figures.find_column(signals, "tip_force") == "act.tip_force"
    assert figures.find_column(signals, "arm.theta") == "arm.theta"
    assert figures.find_column(signals, "nothing") is None
    assert figures.find_column(signals, "time") is None
    assert figures.has_channels(signals)
    assert not figures.has_channels(make_signals(actuator=False))


def test_tau_taken_from_the_block_with_the_ideal_input():
    """Two blocks output ``tip_force``: tau is the one of the block that also outputs v."""
    base = make_signals(n=50)
    names = ["time", "probe.tip_force"] + [n for n in base.dtype.names if n != "time"]
    array = np.zeros(len(base), dtype=[(n, "f8") for n in names])
    for n in base.dtype.names:
        array[n] = base[n]
    array["probe.tip_force"] = 99.0
    columns = figures.common._channel_columns(array, "tip_force")
    assert columns == {"u": "ftc.tip_force_command", "v": "act.tip_force_ideal",
                       "tau": "act.tip_force", "effectiveness": "act.effectiveness[1]"}


# ----------------------------------------------------------------------------------- surfaces

@pytest.mark.parametrize("base, exact, unit", [("gamma", gamma_exact, "[m]"),
                                               ("alpha", alpha_exact, "[rad]")])
def test_surface_draws_the_given_profile_subsampled(base, exact, unit):
    profiles = make_profiles(rows=501, points=41, t_end=5.0)
    figure = figures.surface_figure(profiles, base, max_rows=200)
    ax = figure.axes[0]
    surface = ax.collections[0]
    faces = np.asarray(surface.get_array())
    # the rows drawn: at most ~200, first and last kept
    rows = figures.surfaces._subsample(501, 200)
    assert len(rows) <= 201 and rows[0] == 0 and rows[-1] == 500
    assert faces.size == (len(rows) - 1) * 40
    # each face is coloured by the mean of its corners: compare with the analytic profile
    t = profiles["time"][rows]
    z = exact(t, np.linspace(0.0, 1.0, 41))
    corners = (z[:-1, :-1] + z[1:, :-1] + z[:-1, 1:] + z[1:, 1:]) / 4
    np.testing.assert_allclose(faces, corners.ravel(), rtol=0, atol=1e-12)
    assert ax.get_xlim() == pytest.approx((0.0, 5.0))
    assert ax.get_ylim() == pytest.approx((0.0, 1.0))
    low, high = ax.get_zlim()
    assert low <= z.min() and high >= z.max() and high - low < 1.5 * (z.max() - z.min())
    assert ax.get_xlabel() == "t [s]" and ax.get_ylabel() == "p [m]"
    assert unit in ax.get_zlabel()


def test_surface_positions_follow_length_and_indices():
    profiles = make_profiles(rows=20, points=11, length=2.0)
    figure = figures.surface_figure(profiles, "beam.gamma", length=2.0,
                                    indices=np.arange(0, 110, 10))
    assert figure.axes[0].get_ylim() == pytest.approx((0.0, 2.0))
    with pytest.raises(ValueError):
        figures.surface_figure(profiles, "gamma", indices=np.arange(5))
    with pytest.raises(KeyError):
        figures.surface_figure(profiles, "shear")


# ----------------------------------------------------------------------------------- angle

def test_angle_figure_plots_theta_against_theta_d_and_the_error():
    signals = make_signals()
    theta_d = 1.0
    figure = figures.angle_figure(signals, theta_d)
    top, bottom = figure.axes
    theta = line_by_label(top, r"$\theta(t)$")
    np.testing.assert_array_equal(theta.get_xdata(), signals["time"])
    np.testing.assert_array_equal(theta.get_ydata(), signals["arm.theta"])
    reference = [l for l in top.get_lines() if l is not theta][0]
    assert reference.get_linestyle() == "--"
    assert np.allclose(reference.get_ydata(), theta_d)
    error = bottom.get_lines()[0].get_ydata()
    expected = np.abs(signals["arm.theta"] - theta_d)
    np.testing.assert_allclose(error, expected)
    assert bottom.get_yscale() == "log"
    assert "[rad]" in top.get_ylabel() and bottom.get_xlabel() == "t [s]"


def test_angle_figure_without_theta_raises_keyerror():
    signals = np.zeros(3, dtype=[("time", "f8"), ("x.energy", "f8")])
    with pytest.raises(KeyError, match="theta"):
        figures.angle_figure(signals)


# ----------------------------------------------------------------------------------- channels

def test_channels_figure_draws_u_v_tau_per_channel():
    signals = make_signals()
    figure = figures.channels_figure(signals, full_range=True)
    assert len(figure.axes) == 3
    colours = {"u": "tab:blue", "v": "tab:red", "tau": "black"}
    for i, (ax, name) in enumerate(zip(figure.axes, CHANNEL_NAMES), start=1):
        for key, label, column in (("u", f"$u_{i}$", f"ftc.{name}_command"),
                                   ("v", f"$v_{i}$", f"act.{name}_ideal"),
                                   ("tau", rf"$\tau_{i}$", f"act.{name}")):
            line = line_by_label(ax, label)
            np.testing.assert_array_equal(line.get_ydata(), signals[column])
            assert matplotlib.colors.same_color(line.get_color(), colours[key])
        # the failure is marked where the effectiveness first drops
        marks = [l for l in ax.get_lines() if l.get_linestyle() == ":"]
        assert len(marks) == 1 and marks[0].get_xdata()[0] == pytest.approx(1.0)
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert legend == [f"$u_{i}$", f"$v_{i}$", rf"$\tau_{i}$"]


def test_channels_figure_keeps_the_start_peak_off_scale_unless_full_range():
    signals = make_signals(start_peak=-40.0)
    clipped = figures.channels_figure(signals)
    for ax in clipped.axes:
        low, high = ax.get_ylim()
        assert low > -20.0                       # the -40 (x slope) peak at t = 0 is off scale
        assert any("off scale" in t.get_text() for t in ax.texts)
    full = figures.channels_figure(signals, full_range=True)
    for ax, slope in zip(full.axes, SLOPES):
        assert ax.get_ylim()[0] <= -40.0 * slope
    # without a start peak nothing is clipped
    plain = figures.channels_figure(make_signals())
    assert not any("off scale" in t.get_text() for ax in plain.axes for t in ax.texts)


def test_channels_figure_with_one_channel_only():
    full = make_signals(n=50)
    keep = ["time"] + [n for n in full.dtype.names if "hub_torque" in n or n.endswith("[3]")]
    signals = np.zeros(len(full), dtype=[(n, "f8") for n in keep])
    for n in keep:
        signals[n] = full[n]
    figure = figures.channels_figure(signals)
    assert len(figure.axes) == 1
    assert "tau_3" in figure.axes[0].get_ylabel()
    with pytest.raises(KeyError):
        figures.channels_figure(make_signals(actuator=False))


# ----------------------------------------------------------------------------------- one run

@pytest.mark.slow
def test_write_run_figures_writes_valid_pngs(tmp_path):
    paths = figures.write_run_figures(make_signals(), make_profiles(), tmp_path / "run",
                                      title_prefix="synthetic")
    assert [p.name for p in paths] == ["gamma_surface.png", "alpha_surface.png", "theta.png",
                                       "channels.png", "estimates.png", "energy.png"]
    for path in paths:
        assert path.parent == tmp_path / "run" and path.exists()
        assert_good_png(path)


@pytest.mark.slow
def test_free_run_without_actuator_columns_has_no_channels_png(tmp_path):
    paths = figures.write_run_figures(make_signals(actuator=False), make_profiles(), tmp_path)
    assert [p.name for p in paths] == ["gamma_surface.png", "alpha_surface.png", "theta.png",
                                       "energy.png"]
    assert not (tmp_path / "channels.png").exists()
    assert not (tmp_path / "estimates.png").exists()
    # no profiles at all: the angle figure only
    paths = figures.write_run_figures(make_signals(actuator=False), None, tmp_path / "b")
    assert [p.name for p in paths] == ["theta.png", "energy.png"]


@pytest.mark.slow
def test_result_figures_uses_the_result_parameters(tmp_path, monkeypatch):
    seen = {}
    original_surface, original_angle = figures.surface_figure, figures.angle_figure

    def surface(profiles, column, **kwargs):
        seen.setdefault("surface", []).append((column, kwargs))
        return original_surface(profiles, column, **kwargs)

    def angle(signals, theta_d, **kwargs):
        seen["theta_d"] = theta_d
        return original_angle(signals, theta_d, **kwargs)

    monkeypatch.setattr(figures.runs, "surface_figure", surface)
    monkeypatch.setattr(figures.runs, "angle_figure", angle)
    profiles = make_profiles(rows=30, points=11, length=2.0)
    result = SimpleNamespace(
        system="synthetic", signals=make_signals(), profiles=profiles,
        profile_positions={"beam.gamma": np.arange(11), "beam.alpha": np.arange(11)},
        parameters={"arm": {"arm_length": 2.0}, "ftc": {"theta_d": 0.75}})
    paths = figures.result_figures(result, tmp_path)
    assert len(paths) == 6
    assert seen["theta_d"] == 0.75
    assert [kw["length"] for _, kw in seen["surface"]] == [2.0, 2.0]


# ----------------------------------------------------------------------------------- comparison

@pytest.mark.slow
def test_comparison_figure_puts_the_runs_on_shared_axes(tmp_path):
    proposed = make_signals()
    baseline = make_signals()
    baseline["arm.theta"] = THETA_D + 0.2 * np.exp(-0.5 * baseline["time"])
    figure = figures.build_comparison_figure({"proposed": proposed, "baseline": baseline},
                                             THETA_D)
    main_axes = [ax for ax in figure.axes if ax.get_label() != "inset_axes"
                 and ax.get_subplotspec() is not None]
    assert len(main_axes) == 6
    error_ax = main_axes[0]
    assert error_ax.get_yscale() == "log"
    labels = [l.get_label() for l in error_ax.get_lines()]
    assert labels[0].startswith("proposed") and labels[1].startswith("baseline")
    for line, run in zip(error_ax.get_lines(), (proposed, baseline)):
        np.testing.assert_allclose(line.get_ydata(), np.abs(run["arm.theta"] - THETA_D))
    # the tau panels show the moving RMS of the actuator output
    tau1 = main_axes[3].get_lines()[0].get_ydata()
    np.testing.assert_allclose(tau1, figures.moving_rms(proposed["time"], proposed["act.tip_force"], 0.5))
    path = figures.comparison_figure({"proposed": proposed, "baseline": baseline},
                                     tmp_path / "cmp" / "comparison.png", THETA_D)
    assert path == tmp_path / "cmp" / "comparison.png"
    assert_good_png(path)


def test_comparison_with_runs_without_actuator_columns(tmp_path):
    free = make_signals(actuator=False)
    figure = figures.build_comparison_figure({"free": free, "free again": free})
    assert len([ax for ax in figure.axes if ax.get_subplotspec() is not None]) == 3
    path = figures.comparison_figure({"proposed": make_signals(), "free": free},
                                     tmp_path / "mixed.png")
    assert_good_png(path)
    with pytest.raises(ValueError):
        figures.build_comparison_figure({})


def test_moving_rms_of_a_sine_is_amplitude_over_sqrt2():
    t = np.linspace(0.0, 10.0, 10001)
    level = figures.moving_rms(t, 3.0 * np.sin(2 * np.pi * 2.0 * t), 0.5)   # whole periods
    middle = level[(t > 1.0) & (t < 9.0)]
    np.testing.assert_allclose(middle, 3.0 / math.sqrt(2.0), rtol=2e-3)
    # the window shrinks at the ends: a constant keeps its level everywhere
    np.testing.assert_allclose(figures.moving_rms(t, np.full_like(t, -2.0), 0.5), 2.0)


def test_moving_rms_of_a_record_shorter_than_the_window_keeps_its_length():
    """A 0.05 s run recorded every 0.01 s against the comparison's 0.5 s window."""
    t = np.linspace(0.0, 0.05, 6)
    level = figures.moving_rms(t, np.full_like(t, -2.0), 0.5)
    assert level.shape == t.shape
    np.testing.assert_allclose(level, 2.0)


# ----------------------------------------------------------------------------------- files

def test_load_run_and_command_line(tmp_path):
    from fmpy.util import write_csv

    run = tmp_path / "run"
    run.mkdir()
    write_csv(str(run / "signals.csv"), make_signals(n=60, actuator=False))
    signals, profiles = figures.load_run(run)
    assert profiles is None and "arm.theta" in signals.dtype.names
    assert figures.main([str(run)]) == 0
    assert sorted(p.name for p in run.glob("*.png")) == ["energy.png", "theta.png"]
    assert figures.main(["--compare", f"a={run}", f"b={run}", "--out",
                         str(tmp_path / "c.png")]) == 0
    assert_good_png(tmp_path / "c.png")


# ----------------------------------------------------------------------------------- formats

@pytest.mark.slow
def test_png_is_written_at_200_dpi_or_more(tmp_path):
    """Pixel size = figure size x dpi, read back from the file (PIL), dpi >= 200."""
    from PIL import Image

    width_in, height_in = figures.angle_figure(make_signals()).get_size_inches()
    paths = figures.write_run_figures(make_signals(), make_profiles(), tmp_path)
    theta = next(p for p in paths if p.name == "theta.png")
    with Image.open(theta) as image:
        width, height = image.size
        dpi = image.info["dpi"]
    assert min(dpi) >= 199.5
    assert width >= width_in * 200 - 1 and height >= height_in * 200 - 1
    assert width == pytest.approx(width_in * dpi[0], abs=1)
    assert matplotlib.image.imread(theta).shape[:2] == (height, width)
    for path in paths:  # the cropped 3-D surfaces too
        with Image.open(path) as image:
            assert min(image.info["dpi"]) >= 199.5, path.name


@pytest.mark.slow
@pytest.mark.parametrize("figure_format, magic", [("pdf", b"%PDF"), ("svg", b"<?xml")])
def test_pdf_and_svg_are_written_when_asked(tmp_path, figure_format, magic):
    paths = figures.write_run_figures(make_signals(), make_profiles(rows=60), tmp_path,
                                      figure_format=figure_format)
    assert [p.suffix for p in paths] == [f".{figure_format}"] * 6
    for path in paths:
        assert path.read_bytes()[:len(magic)] == magic and path.stat().st_size > 5_000
    assert not list(tmp_path.glob("*.png"))
    if figure_format == "svg":
        from xml.etree import ElementTree

        assert ElementTree.parse(paths[2]).getroot().tag.endswith("svg")
    with pytest.raises(ValueError, match="jpeg"):
        figures.write_run_figures(make_signals(), None, tmp_path, figure_format="jpeg")


def test_figure_format_option_on_every_figure_command():
    from orchestration.cli.main import make_parser
    from orchestration.results.files import FIGURE_FORMATS

    parser = make_parser()
    for command in (["run"], ["compare"], ["sweep", "s.toml"], ["reproduce"]):
        assert parser.parse_args(command).figure_format == "png"
        for choice in FIGURE_FORMATS:
            assert parser.parse_args([*command, "--figure-format", choice]).figure_format == choice
        with pytest.raises(SystemExit) as exit_info:
            parser.parse_args([*command, "--figure-format", "jpeg"])
        assert exit_info.value.code == 2


# ----------------------------------------------------------------------------------- surfaces

def _surface_axes(figure, label):
    return next(ax for ax in figure.axes if ax.get_label() == label)


def test_surface_panels_have_colour_bars():
    figure = figures.surface_figure(make_profiles(), "gamma")
    surfaces = [ax for ax in figure.axes if ax.name == "3d"]
    assert [ax.get_label() for ax in surfaces] == ["full", "late"]
    assert len(figure.axes) == 4                      # two surfaces, two colour bars
    for ax in surfaces:
        bar = ax.collections[0].colorbar
        assert bar is not None and bar.ax in figure.axes
        # the late residual (|gamma| < 0.1 m) is labelled in mm, the data stay in m
        unit = bar.ax.get_ylabel().rsplit("[", 1)[-1]
        assert unit == ("mm]" if ax.get_label() == "late" else "m]")
        if unit == "mm]":
            assert float(bar.formatter(0.004, 0)) == pytest.approx(4.0)
    # without the late view: one surface and its colour bar
    single = figures.surface_figure(make_profiles(), "gamma", late_view=False)
    assert len(single.axes) == 2 and single.axes[0].collections[0].colorbar is not None


@pytest.mark.parametrize("late_from", [None, 3.0])
def test_late_panel_scale_is_set_by_the_data_after_the_cutoff(late_from):
    profiles = make_profiles(rows=501, points=41, t_end=5.0)
    figure = figures.surface_figure(profiles, "alpha", late_from=late_from, max_rows=50)
    cutoff = 2.5 if late_from is None else late_from   # default: the last half of 0..5 s
    t = np.linspace(0.0, 5.0, 501)
    p = np.linspace(0.0, 1.0, 41)
    late_values = alpha_exact(t[t >= cutoff], p)       # analytic, every row (none skipped)
    late = _surface_axes(figure, "late")
    assert late.collections[0].get_clim() == pytest.approx((late_values.min(), late_values.max()),
                                                           rel=1e-12)
    assert late.get_xlim() == pytest.approx((t[t >= cutoff][0], 5.0))
    assert late.get_zlim() == pytest.approx((late_values.min(), late_values.max()), rel=1e-12)
    everything = alpha_exact(t, p)
    full = _surface_axes(figure, "full")
    assert full.collections[0].get_clim() == pytest.approx((everything.min(), everything.max()))
    assert str(cutoff).rstrip("0").rstrip(".") in late.get_title()


# ----------------------------------------------------------------------------------- log axes, legends

def test_log_axes_span_whole_decades_with_one_label_per_decade():
    figure = figures.angle_figure(make_signals())
    bottom = figure.axes[1]
    figure.canvas.draw()
    error = np.abs(make_signals()["arm.theta"] - THETA_D)
    error = error[error > 0]
    low, high = bottom.get_ylim()
    assert math.log10(low) == pytest.approx(math.floor(math.log10(error.min())))
    assert math.log10(high) == pytest.approx(math.ceil(math.log10(error.max())))
    labelled = [(t.get_loc(), t.label1) for t in bottom.yaxis.get_major_ticks()
                if t.label1.get_visible() and t.label1.get_text() and low <= t.get_loc() <= high]
    assert len(labelled) >= 2
    for value, _ in labelled:                          # powers of ten only
        assert math.log10(value) == pytest.approx(round(math.log10(value)))
    assert not any(t.label1.get_text() for t in bottom.yaxis.get_minor_ticks())
    boxes = [label.get_window_extent() for _, label in labelled]
    for a, b in zip(boxes, boxes[1:]):                  # no two labels overlap
        assert not a.overlaps(b)


def test_comparison_legends_sit_above_the_axes_off_the_curves():
    runs = {"proposed": make_signals(), "baseline": make_signals()}
    figure = figures.build_comparison_figure(runs, THETA_D)
    figure.canvas.draw()
    main_axes = [ax for ax in figure.axes if ax.get_subplotspec() is not None]
    for ax in main_axes:
        legend = ax.get_legend()
        assert legend is not None
        assert legend.get_window_extent().y0 >= ax.get_window_extent().y1 - 1
        if ax.get_yscale() == "log":
            low, high = ax.get_ylim()
            assert math.log10(low) == pytest.approx(round(math.log10(low)))
            assert math.log10(high) == pytest.approx(round(math.log10(high)))


# ----------------------------------------------------------------------------------- estimates, energy

def test_estimates_figure_plots_qhat_qhat_m_and_the_true_inverse_effectiveness():
    signals = make_signals()
    figure = figures.estimates_figure(signals)
    axes = np.array(figure.axes).reshape(3, 2)
    for i in range(1, 4):
        left, right = axes[i - 1]
        np.testing.assert_array_equal(line_by_label(left, rf"$\hat q_{i}$").get_ydata(),
                                      signals[f"ftc.qhat[{i}]"])
        truth = line_by_label(left, rf"$1/\varsigma_{i}(t)$ (actuator)").get_ydata()
        np.testing.assert_allclose(truth, np.where(signals["time"] >= 1.0, 1 / REMAINING[i - 1], 1))
        np.testing.assert_array_equal(line_by_label(right, rf"$\hat Q_{{{i}m}}$").get_ydata(),
                                      signals[f"ftc.Qhat[{i}]"])
        assert "[1]" in left.get_ylabel()
        assert ("[N]" if i == 1 else "[N m]") in right.get_ylabel()
        assert axes[i - 1, 0].get_xlim() == pytest.approx((0.0, 4.0))
    with pytest.raises(KeyError, match="qhat"):
        figures.estimates_figure(make_signals(actuator=False))


def test_energy_figure_plots_energy_and_boundary_power():
    signals = make_signals(t_end=8.0)                  # E = exp(-t): 1 .. 3e-4, log scale
    figure = figures.energy_figure(signals)
    top, bottom = figure.axes
    np.testing.assert_array_equal(top.get_lines()[0].get_ydata(), signals["arm.energy"])
    assert top.get_yscale() == "log" and "[J]" in top.get_ylabel()
    np.testing.assert_array_equal(bottom.get_lines()[0].get_ydata(),
                                  signals["arm.boundary_power"])
    assert "[W]" in bottom.get_ylabel() and bottom.get_xlabel() == "t [s]"
    flat = make_signals(actuator=False)
    flat["arm.energy"] = 1.3 + 0.1 * np.sin(flat["time"])   # within a decade: linear
    one = figures.energy_figure(flat)
    assert len(one.axes) == 1 and one.axes[0].get_yscale() == "linear"


# ----------------------------------------------------------------------------------- sweeps

def _sweep_rows():
    rows = []
    for system in ("paper", "baseline"):
        for a in (0.1, 0.5, 1.0):
            for b in (0.2, 1.0):
                failed = system == "baseline" and (a, b) == (0.1, 0.2)
                rows.append({"system": system, "status": "diverged" if failed else "ok",
                             "a.x": a, "a.y": b, "m_rad": None if failed else 1 + a * b})
    return rows


def test_failed_sweep_points_are_drawn_outside_the_colour_scale():
    rows = _sweep_rows()
    figure = figures.sweep_figure(rows, "m_rad", "a.x", "a.y", ["paper", "baseline"],
                                  labels={"a.x": "x thing [m]", "a.y": "y thing [s]"})
    paper, baseline = figure.axes[:2]
    image = baseline.get_images()[0]
    data = image.get_array()
    assert data.mask[0, 0] and not data.mask.sum() - 1          # only the failed cell, masked
    marks = [l for l in baseline.get_lines() if l.get_label() == "failed or diverged"]
    assert len(marks) == 1
    assert list(marks[0].get_xdata()) == [0] and list(marks[0].get_ydata()) == [0]
    assert not isinstance(marks[0], matplotlib.cm.ScalarMappable)
    assert not [l for l in paper.get_lines() if l.get_label() == "failed or diverged"]
    legend_texts = [t.get_text() for legend in figure.legends for t in legend.get_texts()]
    assert legend_texts == ["failed or diverged"]
    assert baseline.get_xlabel() == "x thing [m]" and baseline.get_ylabel() == "y thing [s]"
    assert "[rad]" in figure.axes[2].get_ylabel()                # the colour bar: metric unit
    # scattered samples: the failed one is a separate cross, not a point of the coloured scatter
    scattered = [dict(r, **{"a.x": r["a.x"] + 0.01 * k}) for k, r in enumerate(rows)]
    sc = figures.sweep_figure(scattered, "m_rad", "a.x", "a.y", ["baseline"])
    ax = sc.axes[0]
    coloured = ax.collections[0]
    assert len(coloured.get_offsets()) == 5 and np.all(np.isfinite(coloured.get_array()))
    cross = [l for l in ax.get_lines() if l.get_label() == "failed or diverged"]
    assert len(cross) == 1 and cross[0].get_xdata()[0] == pytest.approx(0.1 + 0.01 * 6)


def test_failed_point_of_a_line_sweep_sits_on_the_axis_not_at_a_value():
    rows = [r for r in _sweep_rows() if r["a.y"] == 0.2]
    figure = figures.sweep_figure(rows, "m_rad", "a.x", labels={"a.x": "x thing [m]"})
    ax = figure.axes[0]
    figure.canvas.draw()
    marks = [l for l in ax.get_lines() if l.get_label().endswith("failed or diverged")]
    assert len(marks) == 1 and marks[0].get_label() == "baseline: failed or diverged"
    x, y = marks[0].get_transform().transform((0.1, marks[0].get_ydata()[0]))
    assert y == pytest.approx(ax.transAxes.transform((0.0, 0.0))[1])   # on the x axis
    assert x == pytest.approx(ax.transData.transform((0.1, 1.0))[0])
    assert ax.get_xlabel() == "x thing [m]" and ax.get_ylabel() == "m [rad]"


def test_comparison_legend_peak_is_after_the_start_transient_as_in_the_metrics():
    """A one-sample jump at t = 0 (the commands' start peak) is not the legend's peak: the
    legend gives max |tau_i| over t >= 0.1 s, from the synthetic signal's own formula."""
    signals = make_signals(start_peak=-400.0)
    figure = figures.build_comparison_figure({"proposed": signals}, THETA_D)
    t = signals["time"]
    labels = [line.get_label() for ax in figure.axes for line in ax.get_lines()
              if "peak" in line.get_label()]
    assert len(labels) == 3
    for i, label in enumerate(labels):
        late = t >= 0.1 - 1e-9
        tau = np.where(t >= 1.0, REMAINING[i], 1.0) * SLOPES[i] * (i + 1) * np.sin((i + 2) * t)
        assert f"peak t≥0.1 s {np.max(np.abs(tau[late])):.3g}" in label, label
