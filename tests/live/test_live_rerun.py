"""``fmcw live --rerun``: the run streamed to a Rerun recording next to --record (issue 25)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from fmcw.pointcloud import PointCloud, save_npz


def test_live_rerun_writes_points_and_skeletons(tiny_model_path, tmp_path):
    rr = pytest.importorskip("rerun", reason="the rerun extra (rerun-sdk) is not installed")
    save_npz(tmp_path / "r1.npz", [PointCloud.from_fields(k, 0.05 * k, x_m=[0.0, 0.1], y_m=[3.0, 3.1], z_m=[1.0, 1.2],
                                                          velocity_mps=[0.5, -0.5]) for k in range(12)])
    out = tmp_path / "live.rrd"
    r = subprocess.run([sys.executable, "-c", "import sys; from fmcw.cli import main; sys.exit(main())", "live",
                        "--model", str(tiny_model_path), "--replay", str(tmp_path / "r1.npz"), "--replay-r2",
                        str(tmp_path / "r1.npz"), "--speed", "2", "--queue-frames", "64", "--no-web", "--backend",
                        "eager", "--json", "--quiet", "--rerun", str(out), "--record", str(tmp_path / "rec")],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    n = json.loads(r.stdout)["skeletons"]  # under load live may pair fewer than 12: the recording has what it made
    assert n >= 1 and (tmp_path / "rec" / "live.json").is_file()
    rows = {}
    for c in rr.chunk.RrdReader(out).stream().to_chunks():
        rows[str(c.entity_path)] = rows.get(str(c.entity_path), 0) + c.num_rows
    assert rows["/world/skeleton/joints"] == rows["/world/skeleton/bones"] == n
    points = [k for k in rows if k.endswith("points")]
    assert len(points) == 2 and all(rows[k] == 12 for k in points)
