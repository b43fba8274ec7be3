"""Datasets on a fresh machine (issue 11 §6) and trusted only when they match (issue 16 class 5).

- A ``--data mars`` command finds the data in the download cache when
  ``FMCW_DATA`` is unset or names an empty folder.
- Files are checked against the registry on use, with a digest cache kept in
  the cache folder (never in the data folder); a modified file warns, or is
  refused with ``--strict-data``.
- ``data fetch`` has an overall deadline: a server that drips bytes cannot
  hold it (a local HTTP server on 127.0.0.1).
"""

from __future__ import annotations

import hashlib
import http.server
import shutil
import threading
import time
from pathlib import Path

import pytest

from fmcw import datasets
from fmcw.cli import main

SUBSET = ("woutlier/subject1/radar_data_validate.csv", "woutlier/subject1/kinect_data_validate.csv")
TRAIN = ["pose", "train", "--data", "mars", "--subjects", "1", "--parts", "validate", "--model", "mean",
         "--epochs", "1", "--quiet"]


def _cache_with_mars_subset(data_dir: Path, cache: Path, *, copy=False) -> Path:
    """A download cache holding a subset of the real MARS files (symlinks, or copies to modify)."""
    for rel in SUBSET:
        src = data_dir / "mars" / rel
        if not src.is_file():
            pytest.skip(f"{src} absent")
        dst = cache / "mars" / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if copy:
            shutil.copyfile(src, dst)
        else:
            dst.symlink_to(src)
    return cache / "mars"


@pytest.mark.parametrize("fmcw_data", ["unset", "empty-folder"])
def test_data_mars_found_in_the_cache_only(data_dir, tmp_path, monkeypatch, capsys, fmcw_data):
    cache = tmp_path / "cache"
    _cache_with_mars_subset(data_dir, cache)
    monkeypatch.setenv(datasets.CACHE_ENV, str(cache))
    if fmcw_data == "unset":
        monkeypatch.delenv(datasets.DATA_ENV, raising=False)
    else:
        (tmp_path / "emptydata").mkdir()
        monkeypatch.setenv(datasets.DATA_ENV, str(tmp_path / "emptydata"))
    assert main(["data", "path", "mars"]) == 0
    assert capsys.readouterr().out.strip() == str(cache / "mars")
    out = tmp_path / "m.pt"
    assert main([*TRAIN, "-o", str(out)]) == 0, capsys.readouterr().err
    err = capsys.readouterr().err
    assert out.is_file() and "warning" not in err
    # the digests went to the cache folder, not beside the data
    assert (cache / "digests.json").is_file()
    assert not any(p.name == "digests.json" for p in (cache / "mars").rglob("*"))


def test_without_data_anywhere_the_command_names_the_fetch(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(datasets.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.delenv(datasets.DATA_ENV, raising=False)
    assert main([*TRAIN, "-o", str(tmp_path / "m.pt")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "fmcw data fetch mars" in err
    assert not (tmp_path / "m.pt").exists()


def test_modified_file_warns_and_strict_data_refuses(data_dir, tmp_path, monkeypatch, capsys):
    cache = tmp_path / "cache"
    folder = _cache_with_mars_subset(data_dir, cache, copy=True)
    monkeypatch.setenv(datasets.CACHE_ENV, str(cache))
    monkeypatch.delenv(datasets.DATA_ENV, raising=False)
    kinect = folder / SUBSET[1]
    text = kinect.read_text().splitlines(keepends=True)
    kinect.write_text("".join(text[:-1]))  # one skeleton fewer: still loads (radar rows then lack one)
    radar = folder / SUBSET[0]
    with open(radar, "r+b") as fh:  # one digit changed: a silently different number
        fh.seek(200)
        c = fh.read(1)
        fh.seek(200)
        fh.write(b"7" if c != b"7" else b"8")
    with pytest.warns(datasets.DataIntegrityWarning, match="differ from the registry"):
        datasets.use_dataset("mars")
    with pytest.raises(datasets.DataIntegrityError, match="strict-data"):
        with datasets.strict_data():
            datasets.use_dataset("mars")
    assert main([*TRAIN, "--strict-data", "-o", str(tmp_path / "m.pt")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "radar_data_validate.csv" in err and "--strict-data" in err
    assert not (tmp_path / "m.pt").exists()
    # `data verify` says which files differ
    assert main(["data", "verify", "mars"]) == 1
    out = capsys.readouterr().out
    assert f"mismatch   {SUBSET[0]}" in out and "missing    woutlier/subject3/radar_data_test.csv" in out


def test_digest_cache_hashes_a_file_once_until_it_changes(tmp_path, monkeypatch):
    monkeypatch.setenv(datasets.CACHE_ENV, str(tmp_path / "cache"))
    ds = datasets.get_dataset("raw-xwr16xx")
    folder = tmp_path / "raw"
    folder.mkdir()
    f = folder / ds.files[0].path
    f.write_bytes(b"not the capture")
    calls = []
    real = datasets._sha256
    monkeypatch.setattr(datasets, "_sha256", lambda p: calls.append(p) or real(p))
    assert datasets.verify("raw-xwr16xx", folder) == {ds.files[0].path: "mismatch"}
    assert datasets.verify("raw-xwr16xx", folder) == {ds.files[0].path: "mismatch"}
    assert len(calls) == 1
    f.write_bytes(b"changed again, other size")
    datasets.verify("raw-xwr16xx", folder)
    assert len(calls) == 2
    assert (tmp_path / "cache" / "digests.json").is_file() and not (folder / "digests.json").exists()


# --------------------------------------------------------------------------- fetch


class _Handler(http.server.BaseHTTPRequestHandler):
    body = b"x" * 1000
    drip_s = 0.0

    def do_GET(self):  # noqa: N802 (http.server's name)
        self.send_response(200)
        self.send_header("Content-Length", str(len(self.body)))
        self.end_headers()
        if not self.drip_s:
            self.wfile.write(self.body)
            return
        try:
            for k in range(len(self.body)):
                self.wfile.write(self.body[k:k + 1])
                self.wfile.flush()
                time.sleep(self.drip_s)
        except (BrokenPipeError, ConnectionResetError):
            pass

    def log_message(self, *args):
        pass


@pytest.fixture
def server(monkeypatch):
    """A local HTTP server and a registry entry ``local`` whose one file it serves."""
    servers = []

    def start(body=b"x" * 1000, drip_s=0.0, sha=None):
        handler = type("H", (_Handler,), {"body": body, "drip_s": drip_s})
        httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
        httpd.daemon_threads = True
        threading.Thread(target=httpd.serve_forever, daemon=True).start()
        servers.append(httpd)
        url = f"http://127.0.0.1:{httpd.server_address[1]}/f.bin"
        digest = hashlib.sha256(body).hexdigest() if sha is None else sha
        entry = datasets.Dataset("local", "local", "test", "none", (datasets.RemoteFile("sub/f.bin", url, digest),))
        monkeypatch.setitem(datasets.DATASETS, "local", entry)
        return entry

    yield start
    for httpd in servers:
        httpd.shutdown()
        httpd.server_close()


def test_fetch_downloads_and_checks(server, tmp_path, capsys):
    server(body=b"radar" * 100)
    assert main(["data", "fetch", "local", "--dest", str(tmp_path / "d")]) == 0
    assert (tmp_path / "d" / "sub" / "f.bin").read_bytes() == b"radar" * 100
    assert sorted(p.name for p in (tmp_path / "d" / "sub").iterdir()) == ["f.bin"]


def test_fetch_with_a_wrong_checksum_keeps_nothing(server, tmp_path, capsys):
    server(body=b"tampered", sha="0" * 64)
    assert main(["data", "fetch", "local", "--dest", str(tmp_path / "d")]) == 2
    assert "SHA-256" in capsys.readouterr().err
    assert list((tmp_path / "d" / "sub").iterdir()) == []


def test_fetch_deadline_stops_a_dripping_server(server, tmp_path, capsys):
    server(body=b"y" * 10_000, drip_s=0.02)  # 200 s at that rate
    t0 = time.monotonic()
    assert main(["data", "fetch", "local", "--dest", str(tmp_path / "d"), "--timeout-s", "1"]) == 2
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err
    assert elapsed < 10, elapsed
    assert err.count("\n") == 1 and "--timeout-s" in err
    assert list((tmp_path / "d" / "sub").iterdir()) == []  # no partial file, no temporary


@pytest.mark.parametrize("dest", ["a-file", "under-a-file"])
def test_fetch_refuses_a_dest_that_cannot_be_a_folder(server, tmp_path, capsys, dest):
    server()
    (tmp_path / "afile").write_text("x")
    path = tmp_path / "afile" if dest == "a-file" else tmp_path / "afile" / "sub"
    assert main(["data", "fetch", "local", "--dest", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "afile" in err and "Traceback" not in err
    assert (tmp_path / "afile").read_text() == "x"


def test_fetch_timeout_must_be_positive(server, tmp_path, capsys):
    server()
    assert main(["data", "fetch", "local", "--dest", str(tmp_path), "--timeout-s", "0"]) == 2
    assert "--timeout-s" in capsys.readouterr().err
