"""The dataset registry: lookup, local copies through FMCW_DATA, checksums."""

import pytest

from fmcw import datasets
from fmcw.cli import main
from fmcw.errors import FmcwError, ParameterError


def test_every_dataset_has_pinned_urls_and_checksums():
    for ds in datasets.DATASETS.values():
        assert ds.files
        for f in ds.files:
            assert f.url.startswith("https://")
            # URLs are pinned to a 40-hex commit so that checksums stay valid
            assert any(len(part) == 40 for part in f.url.split("/"))
            assert f.sha256 is None or len(f.sha256) == 64


def test_unknown_dataset_is_a_parameter_error():
    with pytest.raises(ParameterError, match="unknown"):
        datasets.get_dataset("nope")


def test_missing_dataset_names_the_fetch_command(tmp_path, monkeypatch):
    monkeypatch.setenv(datasets.DATA_ENV, str(tmp_path / "absent"))
    monkeypatch.setenv(datasets.CACHE_ENV, str(tmp_path / "cache"))
    with pytest.raises(FmcwError, match="fmcw data fetch mars"):
        datasets.dataset_path("mars")


def test_local_copy_matches_registry_checksums(data_dir, monkeypatch):
    monkeypatch.setenv(datasets.DATA_ENV, str(data_dir))
    for name in ("mars", "raw-xwr16xx", "pcap-dca1000"):
        folder = datasets.dataset_path(name)
        assert folder == data_dir / datasets.get_dataset(name).folder
        status = datasets.verify(name)
        assert set(status.values()) == {"ok"}, status


def test_verify_detects_a_corrupted_file(tmp_path):
    ds = datasets.get_dataset("raw-xwr16xx")
    (tmp_path / ds.files[0].path).write_bytes(b"not the capture")
    assert datasets.verify("raw-xwr16xx", tmp_path) == {ds.files[0].path: "mismatch"}


def test_cli_list_and_path(data_dir, monkeypatch, capsys):
    monkeypatch.setenv(datasets.DATA_ENV, str(data_dir))
    assert main(["data", "list"]) == 0
    assert "mars" in capsys.readouterr().out
    assert main(["data", "path", "mars"]) == 0
    assert capsys.readouterr().out.strip() == str(data_dir / "mars")
