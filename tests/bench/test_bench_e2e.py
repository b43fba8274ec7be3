"""fmcw bench e2e: the JSON interface, on a small profile and a tiny network (a few frames, in process)."""

import pytest


def test_e2e_json_keys_and_backends(small_cfg, tiny_model_path, tmp_path):
    from bench.e2e import format_result, measure

    cfg = tmp_path / "small.cfg"
    cfg.write_text(small_cfg.to_text())
    r = measure(str(cfg), str(tiny_model_path), frames=6, scene_frames=2, backend_repeat=3, workers=1, no_temporal=True)
    assert set(r["e2e"]) == {"median_ms", "p99_ms"} and r["e2e"]["p99_ms"] >= r["e2e"]["median_ms"] > 0
    assert set(r["stages"]) == {"chain_r1", "chain_r2", "encode", "model"}
    assert set(r["backends"]) == {"eager", "torchscript", "int8", "lowrank", "onnx"}
    assert r["backends"]["eager"]["mean_abs_diff_cm"] == 0.0
    ok = {k for k, v in r["backends"].items() if not v.get("error") and v["mean_abs_diff_cm"] <= 0.1}
    assert r["backend"] in ok
    assert min(r["backends"][k]["median_ms"] for k in ok) == r["backends"][r["backend"]]["median_ms"]
    assert r["frames_per_s_one_core"] == pytest.approx(1e3 / r["e2e"]["median_ms"])
    assert r["frames_per_s_all_cores"] > 0
    assert "backend" in format_result(r)
