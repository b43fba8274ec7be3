"""Figures a person reads (issue 23): the radars' points under the skeletons, and titles naming the data."""

import numpy as np
import pytest

from fmcw.cli import main
from fmcw.pointcloud import save_npz
from pose import figures
from pose.data import Clouds


@pytest.fixture
def drawn(monkeypatch):
    """The figures written, kept open: ``{path name: figure}``."""
    out = {}

    def keep(fig, path):
        out[str(path).rsplit("/", 1)[-1]] = fig

    monkeypatch.setattr(figures, "_savefig", keep)
    yield out
    import matplotlib.pyplot as plt

    for fig in out.values():
        plt.close(fig)


def _skeletons(n, seed=0):
    rng = np.random.default_rng(seed)
    base = np.zeros((25, 3))
    base[:, 1] = 3.0
    base[:, 2] = np.linspace(0.1, 1.7, 25)
    return base + rng.normal(scale=0.05, size=(n, 25, 3))


def _offsets(ax):
    return [c.get_offsets() for c in ax.collections]


def test_skeletons_with_both_radars_points_front_and_side(drawn):
    rng = np.random.default_rng(1)
    n = 6
    r1 = [np.column_stack([rng.normal(0, 0.3, 10), rng.normal(3, 0.1, 10), np.full(10, 1.0), np.ones((10, 2))])
          for _ in range(n)]
    r2 = [np.column_stack([np.zeros(7), rng.normal(3, 0.1, 7), rng.uniform(0, 1.8, 7), np.ones((7, 2))])
          for _ in range(n)]
    c1, c2 = Clouds.from_list(r1), Clouds.from_list(r2)
    figures.plot_skeletons(_skeletons(n), _skeletons(n, 1), "s.png", frames=[1, 4], clouds=c1, clouds_r2=c2,
                           title="demo: both radars")
    fig = drawn["s.png"]
    assert fig._suptitle.get_text() == "demo: both radars"
    axes = np.array(fig.axes).reshape(2, 2)
    for col, f in enumerate([1, 4]):
        for row, (a, b) in enumerate(((0, 2), (1, 2))):  # front: x-z; side: y-z
            ax = axes[row, col]
            got = _offsets(ax)
            assert len(got) == 2, "R-1's and R-2's points"
            np.testing.assert_allclose(got[0], r1[f][:, [a, b]], atol=1e-6)
            np.testing.assert_allclose(got[1], r2[f][:, [a, b]], atol=1e-6)
            assert "R-1 10, R-2 7 points" in ax.get_title()
            lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 25]
            assert len(lines) == 2  # the joints of truth and prediction
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels == ["R-1 points", "R-2 points", "ground truth", "predicted"]


def test_skeletons_png_names_the_dataset_and_its_split(drawn, tmp_path):
    n = 10
    pred, true = _skeletons(n), _skeletons(n, 1)
    arrays = {"per_joint_mae_cm": np.ones((25, 3)), "pred_m": pred, "true_m": true,
              "euclid_cm": np.ones((n, 25)), "baseline_euclid_cm": np.ones((n, 25))}
    figures.write_figures(tmp_path / "figs", {"data": "mars/woutlier s1,3 test"}, arrays)
    title = drawn["skeletons.png"]._suptitle.get_text()
    assert "mars/woutlier s1,3 test" in title and "4 of 10 frames" in title


def test_pose_predict_figure_draws_the_points_it_predicted_from(tmp_path, capsys, two_radar_model, drawn):
    m = two_radar_model(tmp_path, n=12)
    r1, r2, joints, model = m["r1"], m["r2"], m["joints"], m["model"]
    p1, p2 = tmp_path / "p1.npz", tmp_path / "p2.npz"
    save_npz(p1, r1)
    save_npz(p2, r2)
    truth = tmp_path / "truth.npz"
    np.savez(truth, joints=joints)
    assert main(["pose", "predict", str(model), str(p1), "--r2", str(p2), "--truth", str(truth), "--figure",
                 str(tmp_path / "fig.png"), "-o", str(tmp_path / "a.npz")]) == 0
    fig = drawn["fig.png"]
    assert "p1.npz" in fig._suptitle.get_text() and "p2.npz" in fig._suptitle.get_text()
    front = fig.axes[0]
    k = int(front.get_title().split()[1])  # "frame K (front)"
    got = _offsets(front)
    np.testing.assert_allclose(got[0], np.column_stack([r1[k].points["x_m"], r1[k].points["z_m"]]), atol=1e-5)
    np.testing.assert_allclose(got[1], np.column_stack([r2[k].points["x_m"], r2[k].points["z_m"]]), atol=1e-5)
