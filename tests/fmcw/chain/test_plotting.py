"""``fmcw plot POINTS.npz``: the picture of a point file (issue 11 §4)."""

import numpy as np
import pytest

from fmcw.boards import Mounting
from fmcw.chain import Chain
from fmcw.cli import main
from fmcw.config import RadarConfig
from fmcw.plotting import _colour, _fans, view_geometry
from fmcw.pointcloud import PointCloud, save_npz
from fmcw.provenance import chain_provenance, onchip_provenance


@pytest.fixture(scope="module")
def records():
    cfg = RadarConfig.default()
    return {"r1": chain_provenance(Chain(cfg, mounting=Mounting((0, 0, 1)))),
            "r2": chain_provenance(Chain(cfg, mounting=Mounting.elevation_radar((0, 0, 1)))),
            "board": chain_provenance(Chain(cfg)), "cfg": cfg}


def _clouds(n=5, seed=0, snr=True):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        m = 0 if k == 1 else 8
        out.append(PointCloud.from_fields(frame=k, timestamp_s=0.05 * k, x_m=rng.normal(0, 0.3, m),
                                          y_m=rng.uniform(2, 3, m), z_m=rng.normal(1, 0.4, m),
                                          velocity_mps=rng.normal(0.3, 1, m), range_m=np.full(m, 2.5),
                                          snr_db=rng.uniform(10, 20, m) if snr else np.full(m, np.nan)))
    return out


def test_axes_are_named_for_what_the_board_measures(records):
    r2 = view_geometry(records["r2"])["labels"]
    assert "elevation" in r2["z"] and "azimuth" not in r2["z"]
    assert "not measured" in r2["x"]  # the AWR1642 has no elevation antennas
    r1 = view_geometry(records["r1"])["labels"]
    assert "azimuth" in r1["x"] and "not measured" in r1["z"] and "world" not in r1["x"]
    board = view_geometry(records["board"])["labels"]
    assert board["y"].startswith("y (m, boresight")


def test_fov_wedge_lies_in_the_measured_plane(records):
    g = view_geometry(records["r2"])
    assert g["max_range_m"] == pytest.approx(min(records["cfg"].max_range_m, 6.0), abs=0.1)  # cfarFovCfg's 6 m
    (name, fan), = _fans(g, 5.0)
    assert name == "azimuth field of view"
    np.testing.assert_allclose(fan[:, 0], 0.0, atol=1e-9)  # R-2's fan is vertical: world x = 0
    assert fan[:, 2].max() == pytest.approx(6.0) and fan[:, 2].min() == pytest.approx(-4.0)  # 1 m +- 5 m
    r = np.linalg.norm(fan - g["position_m"], axis=1)
    assert r.max() == pytest.approx(5.0)


def test_velocity_colour_is_centred_on_zero():
    pts = _clouds()[0].points
    _, kw, label = _colour(pts, "velocity")
    assert kw["vmin"] == -kw["vmax"] == -max(np.abs(pts["velocity_mps"]).max(), 0.5)
    assert kw["cmap"] in ("RdBu_r", "coolwarm", "seismic", "bwr")
    assert _colour(_clouds(snr=False)[0].points, "snr") is None


def test_plot_point_file_views_and_gif(tmp_path, records, capsys):
    p = tmp_path / "r2.npz"
    save_npz(p, _clouds(), provenance=records["r2"])
    for kind in ("top", "side", "3d"):
        out = tmp_path / f"{kind}.png"
        assert main(["plot", str(p), "--kind", kind, "-o", str(out)]) == 0
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000
    gif = tmp_path / "a.gif"
    assert main(["plot", str(p), "--frames", "0:4", "--gif", "--color", "snr", "-o", str(gif)]) == 0
    from PIL import Image

    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 4


def test_plot_refusals(tmp_path, records, capsys):
    p = tmp_path / "pts.npz"
    save_npz(p, _clouds(), provenance=records["board"])
    # frame 1 has no points
    assert main(["plot", str(p), "--frames", "1:2", "-o", str(tmp_path / "x.png")]) == 2
    assert "no points in the requested frames" in capsys.readouterr().err
    assert main(["plot", str(p), "--kind", "range-doppler", "-o", str(tmp_path / "x.png")]) == 2
    assert "point file" in capsys.readouterr().err
    assert main(["plot", str(p), "--gif", "-o", str(tmp_path / "x.png")]) == 2
    nosnr = tmp_path / "nosnr.npz"
    save_npz(nosnr, _clouds(snr=False), provenance=onchip_provenance(None))
    assert main(["plot", str(nosnr), "--color", "snr", "-o", str(tmp_path / "y.png")]) == 2
    assert "no SNR" in capsys.readouterr().err
    # an on-chip file without a profile still draws (FoV from the data)
    assert main(["plot", str(nosnr), "-o", str(tmp_path / "z.png")]) == 0
    assert not (tmp_path / "x.png").exists()


def test_plot_capture_frame_draws_each_kind_and_refuses_a_missing_frame(tmp_path):
    from fmcw.capture import open_capture_with_profile
    from fmcw.errors import ParameterError
    from fmcw.plotting import CAPTURE_KINDS, plot_capture_frame
    from fmcw.simulate import run_simulation

    cfg = RadarConfig.default().replace(n_loops=32, n_samples=64)
    run_simulation(cfg, "point", 2, 0, tmp_path / "sim", points=["2.0,0.5,10"], clutter=False)
    cap, prof = open_capture_with_profile(tmp_path / "sim" / "R-1" / "adc_data.bin")
    chain = Chain(prof.config)
    with cap:
        for kind in CAPTURE_KINDS:
            out = tmp_path / f"{kind}.png"
            done = plot_capture_frame(cap, chain, out, frame=-1, kind=kind)
            cloud = done.pop("cloud")
            assert done == {"output": str(out), "frame": 1, "kind": kind, "n_points": 1}  # the one target
            assert cloud.frame == 1 and len(cloud) == 1
            assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        with pytest.raises(ParameterError, match=r"--frame = 2 is outside the allowed range \[-2, 1\]"):
            plot_capture_frame(cap, chain, tmp_path / "no.png", frame=2)
        with pytest.raises(ParameterError, match="--kind"):
            plot_capture_frame(cap, chain, tmp_path / "no.png", kind="top")
    assert not (tmp_path / "no.png").exists()


# ------------------------------------------------------------ readable pictures (issue 23)
def _static_cloud(n=12, frame=0):
    """A static scene, as a real recording of an empty room gives: every point at 0 m/s."""
    rng = np.random.default_rng(frame)
    return PointCloud.from_fields(frame=frame, timestamp_s=0.05 * frame, x_m=rng.uniform(-1, 1, n),
                                  y_m=rng.uniform(1.5, 3, n), z_m=rng.uniform(0.5, 1.5, n),
                                  velocity_mps=np.zeros(n), range_m=np.full(n, 2.0), snr_db=np.full(n, 15.0))


def _pixels(fig):
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)


def _bbox(artist, fig):
    return artist.get_window_extent(fig.canvas.get_renderer())


def test_static_points_are_visible_on_the_white_axes(records):
    import matplotlib.pyplot as plt

    from fmcw.plotting import MIN_VELOCITY_SCALE_MPS, clouds_figure

    cloud = _static_cloud()
    _, kw, _ = _colour(cloud.points, "velocity")
    assert MIN_VELOCITY_SCALE_MPS >= 0.5 and kw["vmin"] == -0.5 and kw["vmax"] == 0.5
    fig = clouds_figure([cloud], records["r1"], kind="top")
    try:
        img = _pixels(fig)
        ax = fig.axes[0]
        h = img.shape[0]
        dark = 0
        for x, y in zip(cloud.x_m, cloud.y_m):
            px, py = ax.transData.transform((x, y))
            patch = img[int(h - py) - 4: int(h - py) + 5, int(px) - 4: int(px) + 5]
            dark += patch.min() < 120  # the point's edge, dark on white
        assert dark == len(cloud), f"only {dark} of {len(cloud)} static points are visible"
    finally:
        plt.close(fig)


def test_3d_view_z_label_is_clear_of_the_colour_bar(records):
    import matplotlib.pyplot as plt

    from fmcw.plotting import clouds_figure

    fig = clouds_figure(_clouds(), records["r1"], kind="3d")
    try:
        fig.canvas.draw()
        ax, bar = fig.axes[0], fig.axes[1]
        z = _bbox(ax.zaxis.label, fig)
        assert z.width > 0 and not z.overlaps(_bbox(bar, fig)) and not z.overlaps(_bbox(bar.yaxis.label, fig))
        assert not _bbox(ax.xaxis.label, fig).overlaps(_bbox(bar, fig))
    finally:
        plt.close(fig)


@pytest.mark.parametrize("kind", ["top", "side"])
def test_r2_views_fill_the_panel_and_the_legend_covers_no_tick_label(records, kind):
    import matplotlib.pyplot as plt

    from fmcw.plotting import clouds_figure

    # R-2's points in world axes all sit at x = 0 (it measures no lateral angle): the top view was a strip
    clouds = []
    for c in _clouds():
        p = c.points.copy()
        p["x_m"] = 0.0
        clouds.append(PointCloud(p, frame=c.frame, timestamp_s=c.timestamp_s))
    fig = clouds_figure(clouds, records["r2"], kind=kind)
    try:
        fig.canvas.draw()
        ax = fig.axes[0]
        box = _bbox(ax, fig)
        fig_w, fig_h = fig.get_size_inches() * fig.dpi
        assert box.width > 0.5 * fig_w and box.height > 0.5 * fig_h, (box, fig_w, fig_h)
        legend = _bbox(fig.legends[0], fig)
        ticks = [t for t in ax.get_xticklabels() + ax.get_yticklabels() if t.get_text()]
        assert ticks
        for t in ticks:
            assert not legend.overlaps(_bbox(t, fig)), t.get_text()
        assert not legend.overlaps(box)  # nor the points
    finally:
        plt.close(fig)


def test_both_radars_in_one_picture_and_r2_from_the_side(tmp_path, records, capsys):
    """The demo's pictures: R-1's and R-2's point files in one side view; a capture's points from the side."""
    import matplotlib.pyplot as plt

    from fmcw.plotting import clouds_figure

    r1, r2 = tmp_path / "r1.npz", tmp_path / "r2.npz"
    save_npz(r1, _clouds(seed=1), provenance=records["r1"])
    save_npz(r2, _clouds(seed=2), provenance=records["r2"])
    out = tmp_path / "both.png"
    assert main(["plot", str(r1), "--overlay", str(r2), "--frames", "2", "--kind", "side", "-o", str(out)]) == 0
    assert "1 frames, 16 points" in capsys.readouterr().err  # 8 of R-1's frame 2 and 8 of R-2's
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fig = clouds_figure(_clouds(seed=1)[2:3], records["r1"], kind="side", name="R-1",
                        overlays=[("R-2", _clouds(seed=2), records["r2"])])
    try:
        texts = [t.get_text() for t in fig.legends[0].get_texts()]
        assert {"R-1 points", "R-2 points", "R-1 position", "R-2 position"} <= set(texts), texts
        z = fig.axes[0].get_ylabel()
        assert "R-1: not measured" in z and "R-2: elevation" in z, z
    finally:
        plt.close(fig)
    # a capture's points from the side, as the demo draws R-2
    from fmcw.simulate import run_simulation

    cfg = RadarConfig.default().replace(n_loops=32, n_samples=64)
    run_simulation(cfg, "point", 1, 0, tmp_path / "sim", points=["2.0,0.5,10,20,10"], clutter=False)
    png = tmp_path / "r2_side.png"
    assert main(["plot", str(tmp_path / "sim" / "R-2" / "adc_data.bin"), "--kind", "points", "--view", "side",
                 "--position-m", "0,0,1", "--roll-deg", "-90", "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", str(r1), "--view", "side", "-o", str(tmp_path / "x.png")]) == 2
