"""Bed signals, tracers, particle fields, the frames.h5 reader, figures and the run report."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from fluidbed.analysis import analyze_run, format_summary_table, load_run
from fluidbed.analysis.flow import (
    bed_height_from_fields,
    bed_signals,
    particle_fields,
    pressure_drop_from_fields,
    select_region,
    select_top_layer,
    tracer_frames,
    tracer_positions,
    tracer_record_short,
)
from fluidbed.analysis.signals import dominant_frequency, pressure_spectrum
from fluidbed.analysis.synthetic import disc_field, grid_centres, write_frames_h5

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------- pressure signal
@settings(max_examples=25, deadline=None)
@given(f0=st.floats(0.5, 8.0), phase=st.floats(0, 2 * math.pi), noise=st.floats(0.0, 0.5))
def test_dominant_frequency_of_noisy_sine(f0, phase, noise):
    fs, T = 100.0, 20.0
    t = np.arange(0, T, 1 / fs)
    rng = np.random.default_rng(0)
    dp = 15000.0 + 300.0 * np.sin(2 * np.pi * f0 * t + phase) + noise * 300.0 * rng.normal(size=t.size)
    nperseg = 512
    f = dominant_frequency(t, dp, nperseg=nperseg)
    assert abs(f - f0) < 0.5 * fs / nperseg  # within half a Welch bin (0.1 Hz)


def test_spectrum_mean_removed_and_resampled():
    t = np.sort(np.random.default_rng(1).uniform(0, 10, 800))  # irregular sampling
    t[0], t[-1] = 0.0, 10.0
    y = 1e4 + np.sin(2 * np.pi * 2.5 * t)
    f, psd = pressure_spectrum(t, y)
    assert psd[0] < 1e-2 * psd.max()  # the 10 kPa mean (PSD ~1e8 at f = 0) is removed
    assert dominant_frequency(t, y) == pytest.approx(2.5, abs=0.05)


def test_bed_signals_from_fields():
    x_c, z_c, dx, dz = grid_centres(0.6, 1.2, 30, 60)
    nt = 64
    t = np.arange(nt) * 0.05
    p = np.zeros((nt, 30, 60))
    p[:, :, 0] = 12000.0 + 100 * np.sin(2 * np.pi * 2.0 * t)[:, None]
    p[:, :, -1] = 50.0
    dp = pressure_drop_from_fields(p)
    assert np.allclose(dp, 11950.0 + 100 * np.sin(2 * np.pi * 2.0 * t))
    eps = np.stack([disc_field(x_c, z_c, [], bed_height=0.81 + 0.02 * (n % 2)) for n in range(nt)])
    h = bed_height_from_fields(eps, z_c)
    assert np.allclose(h[::2], 0.80) and np.allclose(h[1::2], 0.82)
    s = bed_signals(t, dp, h, source="gas fields")
    assert s.mean_pressure_drop == pytest.approx(11950.0, abs=5)
    assert s.mean_bed_height == pytest.approx(0.81)
    assert s.dominant_frequency == pytest.approx(2.0, abs=0.5 * s.frequency_resolution)


# ---------------------------------------------------------------- tracers and particle fields
def _particle_frames(n=2000, nf=5, seed=0):
    rng = np.random.default_rng(seed)
    pos = np.empty((nf, n, 3))
    pos[0] = np.column_stack([rng.uniform(0, 0.6, n), rng.uniform(0, 0.01, n), rng.uniform(0, 0.5, n)])
    for f in range(1, nf):  # particles move: the top layer sinks, the rest rise a little
        pos[f] = pos[0]
        pos[f, :, 2] = np.where(pos[0, :, 2] > 0.45, pos[0, :, 2] - 0.05 * f, pos[0, :, 2] + 0.001 * f)
    return pos


def test_tracers_are_the_top_layer_and_are_followed():
    pos = _particle_frames()
    times = np.arange(5) * 2.0  # 0, 2, 4, 6, 8 s
    tr = tracer_positions(times, pos, t0=2.0, dt=6.0)
    assert (tr.t0, tr.t1) == (2.0, 8.0) and (tr.frame0, tr.frame1) == (1, 4)
    z0 = pos[1, :, 2]
    assert tr.n_tracers == pytest.approx(0.1 * z0.size, abs=1)  # the top 10 %
    assert z0[tr.mask].min() >= z0[~tr.mask].max()  # every tracer above every other particle
    assert np.array_equal(tr.pos1, pos[4])  # positions at T0 + 6 s, same particles (sorted by id)
    # default T0: the last time minus dt
    assert tracer_positions(times, pos).t0 == 2.0
    assert np.array_equal(select_top_layer(pos[0], 0.25), pos[0, :, 2] >= np.quantile(pos[0, :, 2], 0.75))
    box = select_region(pos[0], xmin=0.1, xmax=0.2, zmin=0.0, zmax=0.1)
    assert np.all(pos[0, box, 0] >= 0.1) and np.all(pos[0, box, 2] <= 0.1) and box.sum() > 0
    own = tracer_positions(times, pos, t0=0.0, dt=2.0, mask=box)
    assert own.n_tracers == box.sum() and own.t1 == 2.0


def test_a_record_of_exactly_dt_is_not_short_though_its_frames_are_a_step_off():
    """Frames every 0.25 s, each up to a DEM step (1e-4 s) off its nominal time: 6 s of record are 6 s."""
    jitter = np.random.default_rng(4).uniform(-1e-4, 1e-4, 25)  # the last frame 0.09 ms early
    times = np.arange(25) * 0.25 + jitter
    f0, f1 = tracer_frames(times, None, 6.0)
    assert (f0, f1) == (0, 24) and not tracer_record_short(times, f0, f1, 6.0)
    assert tracer_record_short(times[:21], *tracer_frames(times[:21], None, 6.0), 6.0)  # 5 s of record
    assert tracer_record_short(times, *tracer_frames(times, 2.0, 6.0), 6.0)  # T0 = 2 s: only 4 s follow


def test_particle_fields_binning():
    x_c, z_c, dx, dz = grid_centres(0.3, 0.3, 3, 3)  # 0.1 m cells
    depth = 0.01
    d = np.array([0.01, 0.01, 0.02])
    pos = np.array([[[0.05, 0.005, 0.05], [0.06, 0.005, 0.04], [0.25, 0.005, 0.25]],
                    [[0.05, 0.005, 0.05], [0.15, 0.005, 0.05], [0.25, 0.005, 0.25]]])
    vel = np.zeros_like(pos)
    vel[:, :, 2] = [[1.0, 3.0, -1.0], [1.0, 5.0, -1.0]]
    pf = particle_fields(pos, vel, d, x_c, z_c, depth)
    vp = np.pi * d**3 / 6
    cell = dx * dz * depth
    assert pf.n_frames == 2
    assert pf.solids_fraction[0, 0] == pytest.approx((2 * vp[0] + vp[1]) / 2 / cell)
    assert pf.solids_fraction[1, 0] == pytest.approx(vp[1] / 2 / cell)
    assert pf.solids_fraction[2, 2] == pytest.approx(vp[2] / cell)
    assert pf.u_z[0, 0] == pytest.approx((1.0 + 3.0 + 1.0) / 3)  # equal volumes
    assert pf.u_z[2, 2] == pytest.approx(-1.0)
    assert np.isnan(pf.u_z[1, 1]) and pf.samples[1, 1] == 0
    total = (pf.solids_fraction * cell).sum() * pf.n_frames
    assert total == pytest.approx(2 * vp.sum())  # every particle counted once per frame


# ---------------------------------------------------------------- frames.h5 and the report
LX, LZ, NX, NZ = 0.6, 1.2, 30, 60
U_B = 1.0
DT = 0.02


def _synthetic_run(run_dir, with_bed=True, with_particles=True, name="synthetic"):
    """3 s of a bed with 0.16 m bubbles born every 0.25 s at z = 0.3 m rising at 1 m/s."""
    x_c, z_c, dx, dz = grid_centres(LX, LZ, NX, NZ)
    t = np.arange(0.0, 3.0 + DT / 2, DT)
    births = np.arange(0.1, 2.4, 0.25)
    xs = np.where(np.arange(births.size) % 2 == 0, 0.16, 0.44)

    def scene(tn):
        return [(x, 0.3 + U_B * (tn - tb), 0.16) for tb, x in zip(births, xs)
                if tb <= tn and 0.3 + U_B * (tn - tb) < 1.0]

    eps = np.stack([disc_field(x_c, z_c, scene(tn), bed_height=1.0) for tn in t])
    p = np.zeros_like(eps)
    p[:, :, 0] = 14000.0 + 200 * np.sin(2 * np.pi * 3.0 * t)[:, None]
    kw = {}
    if with_particles:
        pt = np.arange(0.0, 3.0 + 1e-9, 0.1)
        rng = np.random.default_rng(2)
        n = 1500
        p0 = np.column_stack([rng.uniform(0, LX, n), rng.uniform(0, 0.01, n), rng.uniform(0, 1.0, n)])
        pos = np.repeat(p0[None], pt.size, axis=0)
        vel = np.zeros_like(pos)
        vel[:, :, 2] = np.where(p0[:, 0] < LX / 2, 0.2, -0.2)
        kw.update(particle_time=pt, pos=pos, vel=vel, diameter=np.full(n, 4e-3))
    if with_bed:
        kw.update(bed_time=t, pressure_drop=14000.0 + 200 * np.sin(2 * np.pi * 3.0 * t),
                  bed_height=np.full(t.size, 1.0))
    case = {"name": name, "gas": {"u0": 0.322, "density": 1.205, "viscosity": 1.8e-5},
            "particles": {"diameter": 2.9e-4, "density": 2610.0}}
    write_frames_h5(run_dir, x_c, z_c, gas_time=t, eps=eps, p=p, case=case, depth=0.01, **kw)
    expected_crossings = int(np.sum(births + 0.5 <= t[-1]))
    return t, expected_crossings


def test_frames_h5_round_trip(tmp_path):
    t, _ = _synthetic_run(tmp_path / "run")
    run = load_run(tmp_path / "run")
    assert run.u0 == 0.322 and run.case["particles"]["density"] == 2610.0
    assert run.eps.shape == (t.size, NX, NZ) and np.allclose(run.gas_time, t)
    assert run.dx == pytest.approx(LX / NX) and run.lx == pytest.approx(LX) and run.depth == 0.01
    assert run.pos.shape == (31, 1500, 3) and run.diameter.shape == (1500,)
    assert np.array_equal(run.particle_id, np.arange(1500))
    assert run.pressure_drop.shape == t.shape and run.has_bed and run.has_gas and run.has_particles
    part = load_run(tmp_path / "run" / "frames.h5", particles=False, gas_frames=slice(0, 10))
    assert part.pos is None and part.eps.shape == (10, NX, NZ) and part.particle_time.size == 31
    still = load_run(tmp_path / "run", gas=False, particle_frames=[2, 5], velocities=False)
    assert still.vel is None and np.array_equal(still.pos, run.pos[[2, 5]]) and run.vel.shape == run.pos.shape
    # missing groups come back as None
    _synthetic_run(tmp_path / "bare", with_bed=False, with_particles=False)
    bare = load_run(tmp_path / "bare")
    assert bare.pos is None and bare.bed_time is None and not bare.has_bed and bare.has_gas
    with pytest.raises(FileNotFoundError):
        load_run(tmp_path / "nothing")


def test_analyze_run_end_to_end(tmp_path):
    t, n_cross = _synthetic_run(tmp_path / "run")
    s = analyze_run(tmp_path / "run", movie=True)
    out = tmp_path / "run" / "analysis"
    b = s["bubbles"]
    T = t[-1] - t[0]
    assert b["count"] == n_cross
    assert b["frequency"] == pytest.approx(n_cross / (T * LX), rel=1e-9)
    assert b["mean_diameter"] == pytest.approx(0.16, abs=LX / NX)
    assert b["mean_rise_velocity"] == pytest.approx(U_B, rel=0.02)
    assert b["consistency_ratio"] is not None and s["inputs"]["u_mf"] == pytest.approx(0.0709, abs=0.002)
    assert s["bubbles_other_thresholds"]["0.85"]["count"] == n_cross  # sharp-edged discs
    assert s["bed"]["dominant_frequency"] == pytest.approx(3.0, abs=s["bed"]["frequency_resolution"])
    assert s["tracers"]["n_tracers"] == 150 and s["tracers"]["t0"] == 0.0 and s["tracers"]["t1"] == 3.0
    saved = json.loads((out / "summary.json").read_text())
    assert saved["bubbles"]["count"] == n_cross
    header = (out / "bubbles.csv").read_text().splitlines()
    assert header[0].startswith("frame,time,bubble,x,z,area,diameter") and header[0].endswith("track_id")
    assert len(header) - 1 > 5 * n_cross  # one row per bubble per frame
    tracks = (out / "tracks.csv").read_text().splitlines()
    assert len(tracks) - 1 >= n_cross and "end_event" in tracks[0]
    assert len((out / "crossings.csv").read_text().splitlines()) - 1 >= n_cross
    for name in ("void_fraction.png", "void_fraction_series.png", "flow_pattern.png", "pressure.png",
                 "bubble_crossings.png"):
        data = (out / name).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 10_000, name
    movie = out / "movie.mp4"
    assert s["files"]["movie"] in (str(movie), str(movie.with_suffix(".gif")))
    assert (tmp_path / "run" / "analysis" / s["files"]["movie"].split("/")[-1]).stat().st_size > 1000
    text = format_summary_table(s)
    assert "mean bubble diameter" in text and f"{n_cross}" in text
    assert "0.163" not in text and "paper" not in text  # the paper's Table 3 belongs to the paper's case


def test_the_paper_columns_only_for_the_paper_case_at_its_height_and_filter(tmp_path, capsys):
    """The analysis knows no study: the paper's Table 3 comes from the paper study (paper_reference), which
    fluidbed analyze passes in, and only for the paper's case at its measuring height and size filter."""
    from fluidbed.cli import main
    from fluidbed.studies.paper import paper_reference

    _synthetic_run(tmp_path / "run", with_particles=False, name="paper_pseudo2d")
    kw = dict(figures=False, movie=False, extra_thresholds=())
    paper = analyze_run(tmp_path / "run", height=0.8, min_diameter=0.13, reference=paper_reference, **kw)
    text = format_summary_table(paper)
    assert "paper K=16" in text and "0.163" in text and "1.09" in text and "2.5" in text
    assert "0.163" not in format_summary_table(analyze_run(tmp_path / "run", height=0.8, min_diameter=0.13, **kw))
    for other in (dict(height=0.7, min_diameter=0.13), dict(height=0.8)):  # the default filter: 0.078 m here
        assert analyze_run(tmp_path / "run", reference=paper_reference, **other, **kw)["reference"] is None
    assert main(["analyze", str(tmp_path / "run"), "--height", "0.8", "--min-diameter", "0.13"]) == 0
    assert "paper K=16" in capsys.readouterr().out


def test_analyze_run_without_bed_group_uses_fields(tmp_path):
    _synthetic_run(tmp_path / "run", with_bed=False, with_particles=False)
    s = analyze_run(tmp_path / "run", out_dir=tmp_path / "out", figures=False, movie=False,
                    extra_thresholds=())
    assert s["bed"]["source"] == "gas fields"
    assert s["bed"]["mean_pressure_drop"] == pytest.approx(14000.0, abs=20)
    assert s["bed"]["mean_bed_height"] == pytest.approx(1.0, abs=0.021)
    assert s["bubbles_other_thresholds"] == {} and s["tracers"] is None
    assert (tmp_path / "out" / "summary.json").exists()
    assert "tracers" not in format_summary_table(s)


def test_figures_are_png(tmp_path):
    from fluidbed.analysis import figures
    from fluidbed.analysis.flow import tracer_positions

    x_c, z_c, dx, dz = grid_centres(LX, LZ, NX, NZ)
    eps = disc_field(x_c, z_c, [(0.3, 0.5, 0.16)], bed_height=1.0)
    pos = _particle_frames(500, 3)
    figures.plot_void_fraction(eps, x_c, z_c, tmp_path / "a.png", time=1.0, particles=pos[0])
    figures.plot_void_fraction_series(np.stack([eps, eps]), [0.0, 0.1], x_c, z_c, tmp_path / "b.png")
    tr = tracer_positions(np.arange(3.0), pos, t0=0.0, dt=2.0)
    pf = particle_fields(pos, np.ones_like(pos), np.full(500, 4e-3), x_c, z_c, 0.01)
    figures.plot_flow_pattern(tr, x_c, z_c, tmp_path / "c.png", velocity=pf)
    for name in "abc":
        data = (tmp_path / f"{name}.png").read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 5000
    gif = figures.write_movie(np.stack([eps, eps[::-1, :]]), [0.0, 0.1], x_c, z_c, tmp_path / "m.gif")
    assert gif.suffix == ".gif" and gif.stat().st_size > 1000


# ---------------------------------------------------------------- the start-up and the spectrum's record
def _startup_series(t_end=6.0, weight=3400.0, spike=1.3, tau=0.05, f=1.5, amplitude=0.08):
    """ΔP of a bed lifted at t = 0: spike × weight decaying with time constant tau onto the weight,
    with a slugging oscillation of relative amplitude ``amplitude`` at ``f`` Hz."""
    t = np.arange(0.0, t_end, 3e-4)
    dp = weight * (1.0 + (spike - 1.0) * np.exp(-t / tau) + amplitude * np.sin(2 * np.pi * f * t))
    return t, dp


def test_startup_ends_when_the_pressure_drop_settles_near_the_weight():
    from fluidbed.analysis.flow import developed_pressure_drop, startup_end

    t, dp = _startup_series(amplitude=0.0)
    end = startup_end(t, dp, 3400.0)
    # the excess 0.3 exp(-t/tau), averaged over t ± 0.05 s, is 0.3 sinh(1) exp(-t/tau): 10 % at tau ln(3 sinh 1)
    assert end == pytest.approx(0.05 * math.log(3 * math.sinh(1.0)), abs=4e-4)
    t, dp = _startup_series()
    assert startup_end(t[t >= 1.0], dp[t >= 1.0], 3400.0) == pytest.approx(1.0, abs=1e-3)  # a developed record
    assert startup_end(t, 3.0 * dp, 3400.0) is None  # never near it
    assert startup_end(t, dp, 3400.0, tolerance=0.02) > startup_end(t, dp, 3400.0) > end  # the sine adds 4 %
    # the developed ΔP: the weight less buoyancy, plus the gas column
    assert developed_pressure_drop(16247.5, 48.2, 2610.0, 2.0) == pytest.approx(
        16247.5 * (1 - 48.2 / 2610.0) + 48.2 * 9.81 * 2.0)


def test_bed_signals_leave_the_startup_out_and_keep_no_spectrum_of_a_short_record():
    t, dp = _startup_series()
    whole = bed_signals(t, dp)
    s = bed_signals(t, dp, weight=3400.0, reference=3400.0)
    assert whole.startup == "not checked" and whole.t_start is None
    assert s.startup == "detected" and 0.06 < s.t_start < 0.15
    assert s.mean_pressure_drop == pytest.approx(dp[t >= s.t_start].mean())
    assert abs(s.mean_pressure_drop - 3400.0) < abs(whole.mean_pressure_drop - 3400.0)
    assert s.to_dict()["n_samples"] == int((t >= s.t_start).sum())
    # 6 s at 1.5 Hz: Welch bins of 4/6 Hz, the peak at the second: a spectrum, the peak on its own points
    assert s.dominant_frequency == pytest.approx(1.5, abs=s.frequency_resolution / 2)
    assert s.peak_bin_frequency in s.spectrum_f and s.spectrum_note is None
    short = bed_signals(t[t < 2.5], dp[t < 2.5], reference=3400.0)  # bins of 1.6 Hz: the peak in the first
    assert short.dominant_frequency is None and short.spectrum_f is None
    assert "too short for a spectrum: its peak lies in the first bin above 0 Hz" in short.spectrum_note
    given = bed_signals(t, dp, reference=3400.0, t_start=1.0)
    assert given.startup == "given" and given.mean_pressure_drop == pytest.approx(dp[t >= 1.0].mean())
    never = bed_signals(t, 4.0 * dp, reference=3400.0)
    assert never.startup == "not settled" and never.t_start is None
    assert never.mean_pressure_drop == pytest.approx(4.0 * dp.mean())  # the whole record, said to be start-up


def _texts(fig):
    return [t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text"))]


def test_the_pressure_figure_shows_the_weight_and_the_developed_mean():
    from fluidbed.analysis import figures

    t, dp = _startup_series()
    s = bed_signals(t, dp, np.full(t.size, 0.27), weight=3380.0, reference=3400.0)
    fig = figures.plot_pressure_spectrum(s)
    ax = fig.axes[0]
    labels = ax.get_legend_handles_labels()[1]
    assert "bed weight per area 3380 Pa" in labels and "start-up (left out)" in labels
    assert f"mean {s.mean_pressure_drop:.0f} Pa after the start-up" in labels
    mean = next(c for c in ax.collections if c.get_label().startswith("mean"))
    (x0, _), (x1, _) = mean.get_segments()[0]
    assert x0 == pytest.approx(s.t_start) and x1 == pytest.approx(t[-1])  # over the developed part only
    assert ax.get_title() == "pressure drop across the bed (distributor minus outlet)"
    spectrum = fig.axes[2]
    assert spectrum.get_legend_handles_labels()[1] == [f"peak bin {s.peak_bin_frequency:.2f} Hz",
                                                       f"dominant {s.dominant_frequency:.2f} Hz (interpolated)"]
    marker = next(line for line in spectrum.get_lines() if line.get_label().startswith("peak bin"))
    assert marker.get_xdata()[0] == s.peak_bin_frequency  # on the spectrum's own point
    assert abs(s.dominant_frequency - 1.5) < abs(s.peak_bin_frequency - 1.5)
    short = figures.plot_pressure_spectrum(bed_signals(t[t < 0.3], 4 * dp[t < 0.3], weight=3380.0, reference=3400.0))
    assert any(x.startswith("no spectrum: a record of 0.3 s is too short") for x in _texts(short))
    assert "start-up only: ΔP has not settled near the bed weight" in short.axes[0].get_title()


def test_an_empty_histogram_says_no_bubbles():
    from fluidbed.analysis import figures
    from fluidbed.analysis.statistics import CROSSING_COLUMNS

    empty = np.zeros(0, dtype=[(c, "f8") for c in CROSSING_COLUMNS])
    texts = _texts(figures.plot_bubble_crossings(empty, 0.03, 0.17))
    assert "no bubbles crossed z = 0.17 m" in texts and "no bubbles of D_b ≥ 0.03 m" in texts
    one = np.array([(0, 0.4, 0.1, 0.055, 0.28, 44)], dtype=empty.dtype)
    fig = figures.plot_bubble_crossings(one, 0.03, 0.17)
    assert "no bubbles crossed z = 0.17 m" not in _texts(fig)
    assert fig.axes[0].get_xlim()[0] == 0.0  # no negative diameters on the axis


def _overlap(boxes):
    return any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])


def test_figures_fit_their_titles_and_ticks_and_crop_the_freeboard():
    """The default bed's proportions (0.15 x 0.9 m, 15 x 45 cells, bed 0.28 m high)."""
    from fluidbed.analysis import figures
    from fluidbed.analysis.flow import tracer_positions

    x_c, z_c, _, _ = grid_centres(0.15, 0.9, 15, 45)
    eps = disc_field(x_c, z_c, [(0.07, 0.15, 0.05)], bed_height=0.28)
    rng = np.random.default_rng(0)
    pos = np.stack([np.column_stack([rng.uniform(0, 0.15, 2400), rng.uniform(0, 0.004, 2400),
                                     rng.uniform(0, 0.27, 2400)])] * 3)
    fig = figures.plot_void_fraction(eps, x_c, z_c, time=3.0, particles=pos[0])
    top = fig.axes[0].get_ylim()[1]
    assert 0.28 < top < 0.45  # the bed and a quarter of its height above it, not the 0.9 m box
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["ε = 0.8: the bubble threshold", "2,400 particle centres"]
    tr = tracer_positions(np.arange(3.0), pos, t0=0.0, dt=2.0)
    flow = figures.plot_flow_pattern(tr, x_c, z_c)
    renderer = flow.canvas.get_renderer()
    flow.canvas.draw()
    inside = flow.bbox
    title = flow._suptitle.get_window_extent(renderer)
    assert inside.x0 <= title.x0 and title.x1 <= inside.x1 and title.y1 <= inside.y1  # not clipped
    for ax in flow.axes:
        ticks = [lb.get_window_extent(renderer) for lb in ax.get_xticklabels() if lb.get_text()]
        assert len(ticks) >= 2 and not _overlap(ticks)
        assert ax.get_ylim()[1] < 0.45
