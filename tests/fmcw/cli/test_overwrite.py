"""Commands that write a folder never overwrite an earlier run by accident (issue 23).

``fmcw simulate -o DIR``, ``fmcw capture record -o DIR`` and ``fmcw live --record DIR`` refuse a folder that
holds files already (exit 2, one line naming it and ``--overwrite``), leave it as it was, and write into it
with ``--overwrite``.
"""

from __future__ import annotations

import hashlib

import pytest

from fmcw.atomicio import OutputError, check_output_folder
from fmcw.cli import main

SIM = ["simulate", "--scene", "point", "--point", "2.0,0.5,10", "--frames", "2", "--no-clutter", "--quiet"]


def _digests(folder):
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_simulate_over_an_existing_capture_folder_is_refused_and_leaves_it(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(SIM + ["--seed", "1", "-o", str(out)]) == 0
    before = _digests(out)
    assert "R-1/adc_data.bin" in before
    capsys.readouterr()
    # another run (another seed, another format) into the same folder
    assert main(SIM + ["--seed", "2", "--format", "cli", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(out) in err and "--overwrite" in err and "R-1" in err, err
    assert _digests(out) == before
    # on purpose: replaced
    assert main(SIM + ["--seed", "2", "--overwrite", "-o", str(out)]) == 0
    after = _digests(out)
    assert after["R-1/adc_data.bin"] != before["R-1/adc_data.bin"]


def test_an_empty_or_new_folder_needs_no_overwrite(tmp_path):
    (tmp_path / "empty").mkdir()
    assert main(SIM + ["-o", str(tmp_path / "empty")]) == 0
    assert main(SIM + ["-o", str(tmp_path / "new" / "deeper")]) == 0


def test_a_file_is_not_a_folder(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        check_output_folder(f, overwrite=True)


def test_capture_record_refuses_before_it_talks_to_the_card(tmp_path, capsys):
    out = tmp_path / "rec"
    out.mkdir()
    (out / "adc_data.bin").write_bytes(b"\0" * 64)
    # an address nothing answers on: the refusal comes first, without a timeout
    assert main(["capture", "record", "-o", str(out), "--dca-ip", "127.0.0.9", "--timeout", "0.1",
                 "--first-packet-timeout", "0.1"]) == 2
    err = capsys.readouterr().err
    assert "adc_data.bin" in err and "--overwrite" in err
    assert (out / "adc_data.bin").read_bytes() == b"\0" * 64


def test_live_record_refuses_before_it_starts(tmp_path, capsys):
    out = tmp_path / "live"
    out.mkdir()
    (out / "meta.json").write_text("{}")
    assert main(["live", "--model", str(tmp_path / "no_such_model.pt"), "--record", str(out), "--no-web",
                 "--duration-s", "0.1"]) == 2
    err = capsys.readouterr().err
    assert "--record" in err and "meta.json" in err and "--overwrite" in err
