"""Shared fixtures.

Real recordings are found through the ``FMCW_DATA`` environment variable
(``make test`` points it at ``../shared/data``); tests that need a file that
is absent skip with the reason.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import pytest

#: The slowest tests (several seconds each on the 2-core development VM): marked ``slow`` here, in one place, so
#: that ``make check`` (``pytest -m "not slow"``) is a quick loop while ``make test`` still runs everything. A
#: test may also carry ``@pytest.mark.slow`` itself. An entry is a test file, a test in it (``file::name``, every
#: parametrisation) or, ending in ``*``, the tests whose ids start so; an entry that names no test of a collected
#: file is reported in the warnings summary, so the list does not rot unseen.
SLOW = (
    "tests/fmcw/dsp/test_batched_fft.py::test_fftw_wisdom_file_makes_every_later_process_run_the_same_plan",
    "tests/live/test_live_memory.py::test_rss_flat_over_long_fast_replay",
    "tests/live/test_live_browser.py",
    "tests/live/test_live_pipeline.py::test_cli_live_bad_input_exits_2",
    "tests/live/test_live_pipeline.py::test_cli_live_runs_and_exits_zero",
    "tests/live/test_live_temporal.py::test_cli_live_with_a_temporal_checkpoint",
    "tests/bench/test_bench_pose.py",
    "tests/fuzz/test_fuzz_captures.py",
    "tests/fuzz/test_fuzz_checkpoints.py::test_fuzz_checkpoints",
    "tests/fuzz/test_harness.py::test_timeout_stops_a_hang",
    "tests/pose/test_nlp_cli.py::test_cli_train_and_evaluate",
    "tests/pose/test_pose_temporal.py::test_overfits_64_real_mars_frames_well_below_the_mean_pose",
    "tests/pose/test_pose_temporal.py::test_cli_train_evaluate_predict_compress",
    "tests/pose/test_pose_cli.py::test_train_evaluate_predict",
    "tests/hw/test_emulator_chain.py::test_emulate_board_cli",
    "tests/fmcw/cli/test_cli_exit_codes.py::test_wrong_input_exits_2_with_one_line[bench-*",
    "tests/fmcw/cli/test_cli_exit_codes.py::test_wrong_input_exits_2_with_one_line[emulate-board[cfg]-missing]",
    "tests/fmcw/cli/test_cli_exit_codes.py::test_wrong_input_exits_2_with_one_line[board-configure[cfg]-missing]",
    "tests/fmcw/cli/test_cli_exit_codes.py::test_wrong_input_exits_2_with_one_line[pose-train[data]-missing]",
    "tests/fmcw/archive/test_archive.py::test_dask_two_workers_equals_serial",
    "tests/fmcw/archive/test_archive.py::test_dask_skips_corrupt_capture",
    "tests/fmcw/archive/test_archive.py::test_dask_runs_several_partitions_per_task_and_a_failing_one_alone",
    "tests/fmcw/chain/test_chain_stages.py::test_public_steps_equal_chain_stages",
    "tests/fmcw/capture/test_capture_bad.py::test_five_packets_cannot_describe_a_4_gib_stream",
    "tests/fmcw/simulate/test_simulate_signal.py::test_fast_mode_close_to_exact_for_slow_targets",
    "tests/fmcw/outputs/test_atomicio.py::test_ctrl_c_during_capture_export_leaves_a_fifo_target_in_place",
    "tests/fmcw/chain/test_plotting.py::test_plot_point_file_views_and_gif",
    # measured at 1.5 s or more in a `make check` run (2 cores, one of them busy), so that the quick loop stays quick
    "tests/bench/test_bench_e2e.py::test_e2e_json_keys_and_backends",
    "tests/bench/test_bench_archive.py",
    "tests/bench/test_bench_e2e.py::test_e2e_times_a_point_set_checkpoint_as_the_temporal_model",
    "tests/fmcw/archive/test_archive.py::test_worker_killed_mid_run_result_complete_without_duplicates",
    "tests/fmcw/cli/test_cli_exit_codes.py::test_wrong_input_exits_2_with_one_line[archive-compress[sources]-wrong-kind]",
    "tests/fmcw/cli/test_first_run.py::test_compiling_the_kernels_is_announced_once_then_they_come_from_the_cache",
    "tests/fmcw/cli/test_first_run.py::test_not_on_a_pipe",
    "tests/fuzz/test_fuzz_archive.py::test_damaged_archives_are_repaired_by_a_rerun",
    "tests/fuzz/test_fuzz_checkpoints.py::test_a_pickle_payload_is_refused_without_torchs_advice",
    "tests/fuzz/test_fuzz_dca1000.py::test_capture_record_under_spoofing_keeps_the_data_and_reports",
    "tests/fuzz/test_fuzz_live_web.py::test_malformed_requests_log_one_rate_limited_line",
    "tests/fuzz/test_fuzz_live_web.py::test_only_the_page_itself_may_watch",
    "tests/fuzz/test_fuzz_profiles.py::test_mutated_profiles_end_in_config_error_or_a_config",
    "tests/fuzz/test_fuzz_provenance.py::test_hostile_provenance_is_refused",
    "tests/fuzz/test_fuzz_replay.py::test_hostile_replays",
    "tests/fuzz/test_fuzz_sidecars.py::test_hostile_sidecars_through_the_cli",
    "tests/hw/test_uart.py::test_a_long_pending_packet_is_scanned_once_not_on_every_chunk",
    "tests/live/test_live_page.py::test_the_page_labels_what_it_draws",
    "tests/live/test_live_people.py::test_a_simulated_crowd_of_two_gives_two_skeletons_that_pose_predict_tracks_agrees_with",
    "tests/live/test_live_people.py::test_the_page_draws_each_persons_skeleton_in_its_tracks_colour",
    "tests/live/test_live_rerun.py::test_live_rerun_writes_points_and_skeletons",
    "tests/live/test_live_summary.py::test_sigterm_prints_the_same_summary_as_the_end_of_duration",
    "tests/live/test_live_temporal.py::test_cli_live_runs_a_point_set_model[1]",
    "tests/live/test_live_temporal.py::test_cli_live_runs_a_point_set_model[3]",
    "tests/pose/test_pose_cli.py::test_predict_two_radars_from_two_files",
    "tests/pose/test_pose_compress.py::test_compress_cli",
    "tests/pose/test_pose_figures.py::test_pose_predict_figure_draws_the_points_it_predicted_from",
    "tests/pose/test_pose_people.py::test_two_radar_model_gets_each_persons_r2_points_by_depth",
    "tests/pose/test_pose_points.py::test_cli_points_model_and_its_options",
    "tests/pose/test_pose_temporal.py::test_cli_paper_preset",
    "tests/pose/test_pose_temporal.py::test_cli_pool_option_reaches_the_model",
    "tests/pose/test_pose_temporal.py::test_trains_a_few_steps_and_round_trips_through_a_checkpoint[0]",
    "tests/pose/test_pose_train_infra.py::test_summary_history_and_kept_weights_agree_on_the_best_epoch",
)


def _is_slow(nodeid: str, entry: str) -> bool:
    """``entry`` names the test ``nodeid`` (a trailing ``*``: every test whose id starts so)."""
    if entry.endswith("*"):
        return nodeid.startswith(entry[:-1])
    return nodeid == entry or nodeid.startswith(entry + "::") or nodeid.startswith(entry + "[")


@pytest.hookimpl(tryfirst=True)  # before -m and -k deselect: every collected test is here
def pytest_collection_modifyitems(config, items):
    files = {item.nodeid.split("::")[0] for item in items}
    used = set()
    for item in items:
        for entry in SLOW:
            if _is_slow(item.nodeid, entry):
                item.add_marker(pytest.mark.slow)
                used.add(entry)
    stale = [e for e in SLOW if e.split("::")[0] in files and e not in used]
    stale += [e for e in SLOW if not (config.rootpath / e.split("::")[0]).exists()]  # a file moved or deleted
    if stale and not any("::" in str(a) for a in config.args):  # (a run of single tests collects only those)
        warnings.warn(f"tests/conftest.py SLOW names tests that do not exist (rename them there): {stale}",
                      pytest.PytestWarning, stacklevel=1)

@pytest.fixture(scope="session")
def raw_capture_cfg():
    """The :class:`fmcw.config.RadarConfig` of the real raw xWR16xx capture: the packaged profile that the
    registry names for it (``fmcw/profiles/raw_xwr16xx.cfg``; its header says where each number comes from)."""
    from fmcw.capture import packaged_profile
    from fmcw.datasets import get_dataset

    (entry,) = get_dataset("raw-xwr16xx").files
    return packaged_profile(entry.profile, entry.device)


def _data_root():
    root = os.environ.get("FMCW_DATA")
    return Path(root) if root else None


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The folder of real recordings; skips when ``FMCW_DATA`` is unset or missing."""
    root = _data_root()
    if root is None:
        pytest.skip("FMCW_DATA is not set: real recordings unavailable")
    if not root.is_dir():
        pytest.skip(f"FMCW_DATA={root} is not a folder: real recordings unavailable")
    return root


@pytest.fixture(scope="session")
def data_file(data_dir):
    """``data_file("raw/x.bin")`` -> Path, skipping when that file is absent."""

    def get(relative: str) -> Path:
        path = data_dir / relative
        if not path.exists():
            pytest.skip(f"{path} is absent: real recording unavailable")
        return path

    return get
