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
    assert kw["vmin"] == -kw["vmax"] == -np.abs(pts["velocity_mps"]).max()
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
