"""The simulated two-radar dataset: generated through the simulator and the chain, then cached."""

import numpy as np
import pytest

from pose.data import load_dataset
from pose.data.sim import SimSpec, load_sim, sim_cache_dir
from pose.errors import DatasetError


def test_generate_once_then_read_from_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FMCW_CACHE", str(tmp_path))
    opts = dict(n_train_people=1, n_test_people=1, frames_per_sequence=2, motions=("arms",), n_scatterers=60,
                n_loops=16)
    ds = load_sim(progress=False, **opts)
    folder = sim_cache_dir(SimSpec(**opts))
    assert folder.parent == tmp_path and (folder / "spec.json").is_file()
    files = sorted(p.name for p in folder.glob("*.npz"))
    assert files == ["test_s2_arms.npz", "train_s1_arms.npz"]
    assert len(ds) == 4 and ds.two_radar
    assert sorted(np.unique(ds.subject).tolist()) == [1, 2]
    # world axes: R-1 (at 1 m height, no elevation) gives z = 1 m; R-2 (turned 90°) gives x = 0
    if ds.clouds.points.shape[0]:
        np.testing.assert_allclose(ds.clouds.points[:, 2], 1.0, atol=1e-5)
        assert np.all(ds.clouds.points[:, 1] > 0)
    if ds.clouds_xz.points.shape[0]:
        np.testing.assert_allclose(ds.clouds_xz.points[:, 0], 0.0, atol=1e-5)
    # a person standing about 3 m away, head above the floor
    assert 2.0 < np.median(ds.joints_m[:, :, 1]) < 4.0
    assert np.all(ds.joints_m[:, 3, 2] > 1.2)
    stamp = {p.name: p.stat().st_mtime_ns for p in folder.glob("*.npz")}
    again = load_dataset("sim", parts=["test"], **opts)
    assert len(again) == 2 and np.all(again.subject == 2)
    assert stamp == {p.name: p.stat().st_mtime_ns for p in folder.glob("*.npz")}  # not regenerated
    by_folder = load_dataset(f"sim:{folder}")  # the folder's own spec.json
    assert len(by_folder) == 4
    assert stamp == {p.name: p.stat().st_mtime_ns for p in folder.glob("*.npz")}
    with pytest.raises(DatasetError):
        load_sim(parts=["validate"], **opts)


def test_cache_key_follows_the_code(monkeypatch):
    """A change of the simulator or chain source gives another cache folder, not stale files."""
    import pose.data.sim as sim

    spec = SimSpec(n_train_people=1)
    key = spec.key()
    assert key == SimSpec(n_train_people=1).key() != SimSpec(n_train_people=2).key()
    names = {f.name for f in sim._code_files()}
    assert {"signal.py", "chain.py", "cfar.py", "mmpose_awr1642.cfg", "sim.py"} <= names
    monkeypatch.setattr(sim, "code_digest", lambda: "0" * 64)
    assert spec.key() != key


def test_fixed_place_puts_everyone_on_one_mark(tmp_path, monkeypatch):
    monkeypatch.setenv("FMCW_CACHE", str(tmp_path))
    opts = dict(n_train_people=2, n_test_people=0, frames_per_sequence=1, motions=("arms", "walk"),
                n_scatterers=60, n_loops=16, clutter=False)
    fixed = load_sim(progress=False, fixed_place_m=(0.4, 2.2), **opts)
    drawn = load_sim(progress=False, **opts)
    spine_base = 0  # Kinect joint 0; frames: s1 arms, s1 walk, s2 arms, s2 walk
    # the arm-swing people stand on the mark (their pelvis within body-shape differences of it)
    assert np.allclose(fixed.joints_m[::2, spine_base, :2], (0.4, 2.2), atol=0.1), fixed.joints_m[::2, spine_base]
    assert not np.allclose(drawn.joints_m[::2, spine_base, :2], (0.4, 2.2), atol=0.1)
    assert SimSpec(fixed_place_m=[0.4, 2.2]).fixed_place_m == (0.4, 2.2)
    assert SimSpec(fixed_place_m=(0.4, 2.2)).key() != SimSpec().key()
    with pytest.raises(DatasetError, match="fixed_place_m"):
        SimSpec(fixed_place_m=(1.0,))


def test_cli_sim_place_reaches_the_loader(monkeypatch, capsys):
    import pose.data

    from fmcw.cli import main

    seen = {}

    def fake(spec, subjects=None, parts=None, **options):
        seen.update(options, spec=spec)
        raise DatasetError("stop here")

    monkeypatch.setattr(pose.data, "load_dataset", fake)
    assert main(["pose", "train", "--data", "sim", "--sim-place", "0.5,2.5", "-o", "x.pt"]) == 2
    assert seen["spec"] == "sim" and seen["fixed_place_m"] == (0.5, 2.5)
    assert main(["pose", "train", "--data", "sim", "--sim-place", "3", "-o", "x.pt"]) == 2
    assert "--sim-place" in capsys.readouterr().err


def test_first_use_says_so_before_it_starts_with_an_estimate(tmp_path, monkeypatch, capsys):
    """Issue 23: the first use of the simulated dataset takes minutes; it says so, with an estimate, before
    the first sequence is simulated, and how long is left as it goes."""
    import pose.data.sim as sim

    monkeypatch.setenv("FMCW_CACHE", str(tmp_path))
    opts = dict(n_train_people=2, n_test_people=1, frames_per_sequence=2, motions=("arms",), n_scatterers=60,
                n_loops=16)
    seen = []
    real = sim._simulate_sequence

    def spy(*args):
        seen.append(capsys.readouterr().err)
        return real(*args)

    monkeypatch.setattr(sim, "_simulate_sequence", spy)
    load_sim(**opts)
    first = seen[0]
    assert "the simulated dataset: simulating 3 of 3 sequences once (2 frames each, two radars)" in first
    assert str(sim_cache_dir(SimSpec(**opts))) in first and "about" in first
    assert "left" in seen[1] and "(2/3" in seen[1]
    # the default dataset: a few minutes, as measured (120 sequences of 40 frames)
    assert 120 < sim.estimate_sim_seconds(SimSpec(), len(SimSpec().sequences())) < 900
    # cached: nothing to say
    capsys.readouterr()
    load_sim(**opts)
    assert "simulating" not in capsys.readouterr().err
