"""fmcw.config: ConfigError for every kind of bad profile; truncated and hostile text."""

from __future__ import annotations

import re
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fmcw.config import Command, ConfigWarning, RadarConfig
from fmcw.errors import ConfigError, FmcwError

BASE = """\
sensorStop
flushCfg
dfeDataOutputMode 1
channelCfg 15 3 0
adcCfg 2 1
adcbufCfg -1 0 1 1 1
profileCfg 0 77 30 7 62 0 0 60.012 1 128 2500 0 0 30
chirpCfg 0 0 0 0 0 0 0 1
chirpCfg 1 1 0 0 0 0 0 2
frameCfg 0 1 128 0 50 1 0
cfarCfg -1 0 2 8 4 3 0 15.0 1
sensorStart
"""


def line_of(text, prefix):
    for number, line in enumerate(text.splitlines(), start=1):
        if line.startswith(prefix):
            return number
    raise AssertionError(prefix)


def sub(old, new, text=BASE):
    assert old in text
    return text.replace(old, new)


def error_of(text, **kwargs):
    with pytest.raises(ConfigError) as info:
        RadarConfig.from_text(text, source="bad.cfg", warn=False, **kwargs)
    err = info.value
    assert isinstance(err, FmcwError) and isinstance(err, ValueError)
    assert str(err).startswith("bad.cfg")
    return err


def test_base_is_valid():
    cfg = RadarConfig.from_text(BASE, warn=False)
    assert cfg.n_tx == 2 and cfg.warnings == []


@pytest.mark.parametrize(
    "old, new, command, field, fragment",
    [
        # wrong argument count
        ("profileCfg 0 77 30 7 62 0 0 60.012 1 128 2500 0 0 30", "profileCfg 0 77 30 7 62 0 0 60.012 1 128 2500 0 0",
         "profileCfg", None, "13 arguments given; profileCfg takes 14"),
        ("frameCfg 0 1 128 0 50 1 0", "frameCfg 0 1 128 0 50 1 0 9", "frameCfg", None, "takes 7"),
        ("cfarCfg -1 0 2 8 4 3 0 15.0 1", "cfarCfg -1 0 2 8 4 3 0 15.0 1 1", "cfarCfg", None,
         "7 (SDK 1.x) or 8 (SDK 2.x) or 9 (SDK 3.x)"),
        # not a number
        ("profileCfg 0 77 ", "profileCfg 0 abc ", "profileCfg", "startFreq", "'abc' is not a number"),
        ("profileCfg 0 77 ", "profileCfg 0 nan ", "profileCfg", "startFreq", "'nan' is not a number"),
        ("profileCfg 0 77 ", "profileCfg 0 inf ", "profileCfg", "startFreq", "'inf' is not a number"),
        ("profileCfg 0 77 ", "profileCfg 0 1e999 ", "profileCfg", "startFreq", "not a finite number"),
        ("chirpCfg 1 1 0 0 0 0 0 2", "chirpCfg 1 1 0 0 0 0 0 x2", "chirpCfg", "txEnable", "not a number"),
        ("frameCfg 0 1 128", "frameCfg 0 1 .", "frameCfg", "numLoops", "not a number"),
        # a field outside its range
        ("frameCfg 0 1 128", "frameCfg 0 1 256", "frameCfg", "numLoops", "numLoops = 256 is outside the allowed range [1, 255]"),
        ("frameCfg 0 1 128", "frameCfg 0 1 0", "frameCfg", "numLoops", "[1, 255]"),
        ("channelCfg 15 3 0", "channelCfg 16 3 0", "channelCfg", "rxChannelEn", "[1, 15]"),
        ("adcCfg 2 1", "adcCfg 3 1", "adcCfg", "numADCBits", "[0, 2]"),
        # ADC window after the ramp
        ("0 0 60.012 1 128 2500", "0 0 60.012 1 160 2500", "profileCfg", "rampEndTime",
         "ADC window ends after the ramp"),
        ("30 7 62 0 0", "30 7 55 0 0", "profileCfg", "rampEndTime", "allowed: rampEndTime >= 58.2 us"),
        # sample rate or count beyond the device (device unknown: loosest limits)
        ("1 128 2500 0", "1 128 20000 0", "profileCfg", "digOutSampleRate", "at most 18750 ksps"),
        ("1 128 2500 0", "1 1025 12500 0", "profileCfg", "numAdcSamples", "allowed: [2, 1024]"),
        ("60.012 1 128", "260 1 128", "profileCfg", "freqSlopeConst", "[-250, 250]"),
        ("profileCfg 0 77 ", "profileCfg 0 80.5 ", "profileCfg", "rampEndTime", "allowed: inside one of"),
        # chirp indices outside the defined chirps
        ("frameCfg 0 1 128", "frameCfg 0 2 128", "frameCfg", "chirpEndIdx", "chirp 2 (of chirps 0..2) is not defined"),
        ("frameCfg 0 1 128", "frameCfg 3 3 128", "frameCfg", "chirpStartIdx", "defined chirps: 0..1"),
        ("frameCfg 0 1 128", "frameCfg 1 0 128", "frameCfg", "chirpEndIdx", "before chirpStartIdx"),
        # a chirp whose TX is not enabled
        ("channelCfg 15 3 0", "channelCfg 15 1 0", "chirpCfg", "txEnable", "txEnable = 2 (chirp 1) uses TX not enabled"),
        # frame period shorter than the active chirping time (128 x 2 x 92 us = 23.552 ms)
        ("frameCfg 0 1 128 0 50 1 0", "frameCfg 0 1 128 0 20 1 0", "frameCfg", "framePeriodicity",
         "shorter than the active chirping time 23.552 ms"),
        # a frame that uses no defined profile
        ("chirpCfg 1 1 0 0", "chirpCfg 1 1 2 0", "chirpCfg", "profileId", "profileId = 2 (chirp 1) is not a defined profile"),
        # adcCfg and adcbufCfg disagree
        ("adcbufCfg -1 0 1 1 1", "adcbufCfg -1 1 1 1 1", "adcbufCfg", "adcOutputFmt", "disagrees"),
        ("dfeDataOutputMode 1", "dfeDataOutputMode 3", "dfeDataOutputMode", "modeType", "no advFrameCfg"),
    ],
)
def test_errors_name_line_command_field(old, new, command, field, fragment):
    text = sub(old, new)
    err = error_of(text)
    assert err.command == command
    assert err.field == field
    assert fragment in str(err), str(err)
    assert err.source == "bad.cfg"
    changed = [n for n, ln in enumerate(text.splitlines(), start=1) if new in ln][0]
    expected = changed if text.splitlines()[changed - 1].startswith(command) else line_of(text, "chirpCfg 1 1")
    assert err.line == expected
    assert f"line {err.line}" in str(err) and command in str(err)


def test_range_is_named():
    err = error_of(sub("frameCfg 0 1 128", "frameCfg 0 1 999"))
    assert re.search(r"numLoops = 999 is outside the allowed range \[1, 255\]", str(err))


def test_device_limits():
    # xWR16xx: 5 MHz IF, complex 1x at most 6.25 Msps (mmWaveLink); unknown device: 18.75 Msps
    text = sub("1 128 2500 0", "1 128 7000 0").replace("62 0 0 60.012", "62 0 0 20")
    assert RadarConfig.from_text(text, warn=False).sample_rate_hz == 7e6
    err = error_of(text, device="xwr16xx")
    assert err.field == "digOutSampleRate" and "at most 6250 ksps" in str(err)
    assert RadarConfig.from_text(text, device="AWR1843BOOST", warn=False).device == "xwr18xx"
    # 2 RX complex: 2048 samples fit the 16 kB ADC buffer; 4 RX do not
    two_rx = sub("channelCfg 15 3 0", "channelCfg 3 3 0",
                 sub("0 0 60.012 1 128 2500", "0 0 2 1 2048 12500")).replace("30 7 62 0", "10 7 175 0")
    assert RadarConfig.from_text(two_rx, device="xwr18xx", warn=False).n_samples == 2048
    err = error_of(two_rx.replace("channelCfg 3 3 0", "channelCfg 15 3 0"), device="xwr18xx")
    assert err.field == "numAdcSamples" and "[2, 1024]" in str(err)
    # 60 GHz devices sweep within 57-64 GHz
    err = error_of(BASE, device="xwr68xx")
    assert err.field == "rampEndTime" and "57-61 GHz" in str(err)


def test_missing_commands():
    for name in ("channelCfg", "adcCfg", "adcbufCfg", "profileCfg", "chirpCfg"):
        text = "\n".join(ln for ln in BASE.splitlines() if not ln.startswith(name))
        err = error_of(text)
        assert err.command == name and "no " + name in str(err)
    text = "\n".join(ln for ln in BASE.splitlines() if not ln.startswith("frameCfg"))
    assert "neither frameCfg nor advFrameCfg" in str(error_of(text))
    err = error_of("")
    assert "no channelCfg" in str(err)


def test_not_a_command_name():
    err = error_of(BASE.replace("flushCfg", "\u00ff\u00d8\u00ff\u00e0 JFIF"))
    assert err.line == 2 and "not a CLI command name" in str(err)
    err = error_of(BASE.replace("flushCfg", "1234 5"))
    assert err.line == 2


def test_inline_percent_is_an_argument():
    # the board has no inline comments: "% ..." after a command is more arguments
    err = error_of(BASE.replace("adcCfg 2 1", "adcCfg 2 1 % 16 bit complex"))
    assert err.command == "adcCfg" and "arguments given" in str(err)


def test_comments_blank_lines_crlf_and_tabs():
    text = "% header\n\n" + BASE.replace("\n", "\r\n").replace("channelCfg 15 3 0", "  channelCfg\t15  3 0 ")
    assert RadarConfig.from_text(text, warn=False) == RadarConfig.from_text(BASE, warn=False)


def test_prefix_numbers_warn_or_refuse_in_strict_mode():
    text = sub("chirpCfg 1 1 0 0 0 0 0 2", "chirpCfg 1 1 0 0 0 0 0 2b")
    with pytest.warns(ConfigWarning, match=r"txEnable = '2b' read as 2"):
        cfg = RadarConfig.from_text(text)
    assert cfg.chirps[1].tx_mask == 2
    err = error_of(text, strict=True)
    assert (err.command, err.field, err.line) == ("chirpCfg", "txEnable", 9) and "strict" in str(err)
    # an integer field written as a decimal: atoi reads the integer part
    with pytest.warns(ConfigWarning, match="numLoops = '64.5' read as 64"):
        assert RadarConfig.from_text(sub("frameCfg 0 1 128", "frameCfg 0 1 64.5")).n_loops == 64


def test_hex_flash_offset_in_calib_data():
    cfg = RadarConfig.from_text(BASE.replace("sensorStart", "calibData 1 0 0x1F0000\nsensorStart"), warn=False)
    c = [c for c in cfg.commands if c.name == "calibData"][0]
    assert c["flashOffset"] == 0x1F0000
    assert "calibData 1 0 0x1F0000" in cfg.to_text()
    assert RadarConfig.from_text(cfg.to_text(), warn=False) == cfg


def test_duplicates_warn_last_counts():
    text = BASE.replace("frameCfg 0 1 128 0 50 1 0", "frameCfg 0 1 128 0 50 1 0\nframeCfg 0 1 64 0 50 1 0")
    cfg = RadarConfig.from_text(text, warn=False)
    assert cfg.n_loops == 64 and any("frameCfg is given 2 times" in w for w in cfg.warnings)
    assert RadarConfig.from_text(cfg.to_text(), warn=False) == cfg


def test_advanced_frame_refused_for_processing(data_file):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        cfg = RadarConfig.from_file(data_file("cfg/ti_sdk_3_5/xwr16xx_profile_advanced_subframe.cfg"))
    assert cfg.is_advanced and cfg.n_frames == 0
    for name in ("n_loops", "n_samples", "range_resolution_m", "max_velocity_mps", "frame_bytes", "tx_order",
                 "frame_period_s", "n_tx"):
        with pytest.raises(ConfigError, match="advanced frame config not supported for processing"):
            getattr(cfg, name)
    assert [s.n_loops for s in cfg.subframes] == [16, 16, 64, 32]
    sub2 = cfg.subframe(2)
    assert not sub2.is_advanced and sub2.n_samples == 104 and sub2.n_loops == 64
    assert sub2.frame_period_s == pytest.approx(0.4)  # the whole advanced frame: 4 x 100 ms
    assert sub2.processing.cfar_range.threshold_db == 9.3 and sub2.processing.multi_obj_beamforming.enabled is False
    assert sub2.processing.cfar_fov_range_m == (33.75, 93.75)
    with pytest.raises(ConfigError):
        cfg.subframe(4)
    summary = cfg.summary()
    assert summary["n_loops"] is None and len(summary["subframes"]) == 4
    assert summary["subframes"][1]["n_samples"] == 960


def test_advanced_frame_errors():
    adv = BASE.replace("dfeDataOutputMode 1", "dfeDataOutputMode 3").replace(
        "frameCfg 0 1 128 0 50 1 0", "advFrameCfg 2 0 0 1 0\nsubFrameCfg 0 0 0 2 16 100 0 1 1 100")
    err = error_of(adv)
    assert err.command == "advFrameCfg" and "subFrameCfg 1 is missing" in str(err)
    ok = adv.replace("subFrameCfg 0 0 0 2 16 100 0 1 1 100",
                     "subFrameCfg 0 0 0 2 16 100 0 1 1 100\nsubFrameCfg 1 0 0 2 16 100 0 1 1 100")
    assert RadarConfig.from_text(ok, warn=False).is_advanced
    err = error_of(ok.replace("subFrameCfg 1 0 0 2 16", "subFrameCfg 1 0 1 2 16"))
    assert err.command == "subFrameCfg" and err.field == "numOfChirps"
    err = error_of(ok.replace("subFrameCfg 1 0 0 2 16 100", "subFrameCfg 1 0 0 2 16 1"))
    assert err.field == "burstPeriodicity" and "shorter than the active chirping time" in str(err)


def test_tx_order_needs_one_tx_per_chirp():
    text = sub("chirpCfg 1 1 0 0 0 0 0 2", "chirpCfg 1 1 0 0 0 0 0 3")
    cfg = RadarConfig.from_text(text, warn=False)
    assert cfg.tdm.tx_masks == (1, 3) and cfg.n_tx == 2
    with pytest.raises(ConfigError, match="exactly one TX per chirp"):
        cfg.tx_order


def test_frame_mixing_profiles_is_refused_for_derived_quantities():
    text = sub("chirpCfg 1 1 0", "chirpCfg 1 1 1").replace(
        "chirpCfg 0 0", "profileCfg 1 77 30 7 62 0 0 30 1 128 2500 0 0 30\nchirpCfg 0 0")
    cfg = RadarConfig.from_text(text, warn=False)
    with pytest.raises(ConfigError, match="use profiles \\[0, 1\\]"):
        cfg.range_resolution_m


# ------------------------------------------------------------- files


def test_missing_file_folder_binary_and_huge(tmp_path):
    with pytest.raises(ConfigError, match="no such file") as info:
        RadarConfig.from_file(tmp_path / "nope.cfg")
    assert info.value.source.endswith("nope.cfg")
    with pytest.raises(ConfigError, match="folder"):
        RadarConfig.from_file(tmp_path)
    binary = tmp_path / "adc_data.bin"
    binary.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(ConfigError, match="NUL bytes"):
        RadarConfig.from_file(binary)
    huge = tmp_path / "huge.cfg"
    huge.write_bytes(b"% x\n" * (300_000))
    with pytest.raises(ConfigError, match=r"over the limit of 1048576 bytes \(max_profile_bytes\); raise it "
                                          r"with --max-profile-kb"):
        RadarConfig.from_file(huge)
    latin = tmp_path / "latin.cfg"
    latin.write_bytes(b"% 30 \xb5s idle\n" + BASE.encode())
    assert RadarConfig.from_file(latin, warn=False).n_loops == 128


def test_very_long_fields():
    err = error_of(sub("frameCfg 0 1 128", "frameCfg 0 1 " + "9" * 5000))
    assert err.field == "numLoops" and "5000 characters" in str(err)
    err = error_of(sub("profileCfg 0 77 ", "profileCfg 0 " + "7" * 400 + " "))
    assert err.field == "startFreq"
    too_many = BASE.replace("sensorStart", "compRangeBiasAndRxChanPhase 0" + " 1 0" * 3000)
    assert "at most 4096" in str(error_of(too_many))


def test_every_truncation_of_a_real_profile_is_an_error_or_a_config():
    text = RadarConfig.default().to_text()
    parsed = refused = 0
    for cut in list(range(0, len(text), 7)) + [len(text)]:
        try:
            cfg = RadarConfig.from_text(text[:cut], warn=False)
        except ConfigError:
            refused += 1
            continue
        parsed += 1
        # what a cut text gives is a whole profile: it writes itself out and reads back the same
        again = RadarConfig.from_text(cfg.to_text(), warn=False)
        assert again.to_text() == cfg.to_text() and again.frame_bytes == cfg.frame_bytes > 0, cut
    assert refused > 0 and parsed > 0  # the empty text is refused, the whole text is read


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=400))
def test_garbage_bytes_give_config_error(data):
    with pytest.raises(ConfigError):  # 400 random bytes are never a whole chirp profile
        RadarConfig.from_text(data, warn=False)


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_mutated_fields_give_config_error_or_valid_config(data):
    lines = BASE.splitlines()
    k = data.draw(st.integers(2, len(lines) - 2))
    tokens = lines[k].split()
    j = data.draw(st.integers(0, len(tokens)))
    token = data.draw(st.one_of(
        st.sampled_from(["-1", "0", "1e9", "-1e9", "0x10", "", "1.5", "999999999999", "+", "-.", "1e-9"]),
        st.text(alphabet="0123456789.-+eExa ", max_size=6)))
    if j == len(tokens):
        tokens.append(token)
    else:
        tokens[j] = token
    lines[k] = " ".join(tokens)
    try:
        cfg = RadarConfig.from_text("\n".join(lines), warn=False)
    except ConfigError:
        return
    assert RadarConfig.from_text(cfg.to_text(), warn=False) == cfg


# --------------------------------------------------------- built in code


def test_constructor_validates_commands():
    cfg = RadarConfig.from_text(BASE, warn=False)
    commands = list(cfg.commands)
    assert RadarConfig(commands) == cfg
    bad = [c.with_values(numLoops=0) if c.name == "frameCfg" else c for c in commands]
    with pytest.raises(ConfigError, match=r"numLoops = 0 is outside the allowed range \[1, 255\]"):
        RadarConfig(bad)
    with pytest.raises(ConfigError, match="not a number"):
        RadarConfig([c.with_values(numLoops="8") if c.name == "frameCfg" else c for c in commands])
    with pytest.raises(ConfigError, match="arguments given"):
        RadarConfig(commands + [Command("adcCfg", (2,), "any")])
    with pytest.raises(ConfigError, match="Command objects"):
        RadarConfig(["channelCfg 15 3 0"])


# ------------------------------------------------- issue 16: bounded work, no hangs


def _best_cpu_seconds(parse, repeats=3):
    """The least CPU time of `repeats` calls, and the last result: CPU time is blind to other processes
    competing for the core, and the least of a few is blind to one collection or page-fault burst; a
    quadratic parse still shows as a hundredfold ratio."""
    import time

    best, result = float("inf"), None
    for _ in range(repeats):
        t0 = time.process_time()
        result = parse()
        best = min(best, time.process_time() - t0)
    return best, result


def _repeated(line, n_bytes):
    head, tail = BASE.split("frameCfg")
    return head + (line + "\n") * (n_bytes // (len(line) + 1)) + "frameCfg" + tail


@pytest.mark.parametrize("line, chirps", [("chirpCfg 0 0 0 0 0 0 0 1", "0"),
                                          ("chirpCfg 0 511 0 0 0 0 0 1", "0..511")])
def test_a_repeated_chirp_line_gives_one_warning_and_linear_work(line, chirps):
    small, large = _repeated(line, 50_000), _repeated(line, 500_000)
    times = []
    for text in (small, large):
        seconds, cfg = _best_cpu_seconds(lambda: RadarConfig.from_text(text, warn=False))
        times.append(seconds)
        n = text.count(line + "\n")
        first = line_of(text, line)
        if chirps == "0":  # BASE defines chirp 0 with this very line: the copies after it redefine it
            n, first = n - 1, line_of(text, "chirpCfg 1 1") + 1
        last = first + n - 1
        notes = [w for w in cfg.warnings if "chirpCfg" in w]
        assert len(cfg.warnings) == 1 and len(notes) == 1, cfg.warnings[:3]
        assert notes[0] == (f"<string>: chirpCfg redefined {n} times, lines {first}..{last} (chirps {chirps}); "
                            "the last definition of each chirp counts")
    # ten times the text: about ten times the work, not a hundred (generous for a loaded machine)
    assert times[1] < 30 * max(times[0], 0.02), times


def test_redefinition_counts_and_lines_are_exact():
    text = BASE.replace("chirpCfg 1 1 0 0 0 0 0 2",
                        "chirpCfg 1 1 0 0 0 0 0 2\nchirpCfg 0 1 0 0 0 0 0 1\nchirpCfg 1 1 0 0 0 0 0 2")
    cfg = RadarConfig.from_text(text, warn=False)
    first = line_of(text, "chirpCfg 0 1")
    assert cfg.warnings == [f"<string>: chirpCfg redefined 2 times, lines {first}..{first + 1} (chirps 0..1); "
                            "the last definition of each chirp counts"]
    assert cfg.tdm.tx_masks == (1, 2)  # the last definition of each chirp


def test_repeated_numeric_prefix_notes_are_aggregated():
    text = BASE.replace("chirpCfg 0 0 0 0 0 0 0 1", "chirpCfg 0 0 0 0 0 0 0 1x\n" * 3000)
    with pytest.warns(ConfigWarning) as record:
        cfg = RadarConfig.from_text(text)
    prefix = [w for w in cfg.warnings if "read as 1" in w]
    assert len(prefix) == 1 and "(3000 times, lines 8..3007)" in prefix[0]
    assert len(record) == len(cfg.warnings) == 2


def test_profile_text_over_the_limit_is_refused_before_parsing(tmp_path):
    from fmcw.limits import Limits, use_limits

    with use_limits(Limits(max_profile_bytes=100)):
        err = error_of(BASE)
    assert f"{len(BASE)} bytes is over the limit of 100 bytes (max_profile_bytes)" in str(err)
    assert "--max-profile-kb" in str(err)
    path = tmp_path / "p.cfg"
    path.write_text(BASE)
    with use_limits(Limits(max_profile_bytes=100)):
        with pytest.raises(ConfigError, match="p.cfg: chirp profile: .* over the limit of 100 bytes"):
            RadarConfig.from_file(path)
    assert RadarConfig.from_file(path, warn=False, limits=Limits(max_profile_bytes=1000)).n_loops == 128


def test_a_fifo_or_device_given_as_a_profile_is_refused_at_once(tmp_path, capsys):
    import os
    import signal
    import time

    from fmcw.cli import main

    fifo = tmp_path / "pipe.cfg"
    os.mkfifo(fifo)
    signal.alarm(20)  # a regression would block on open(): fail instead of hanging the suite
    try:
        t0 = time.perf_counter()
        with pytest.raises(ConfigError, match=r"pipe.cfg: chirp profile is a FIFO, not a regular file"):
            RadarConfig.from_file(fifo)
        if os.path.exists("/dev/zero"):
            with pytest.raises(ConfigError, match=r"/dev/zero: chirp profile is a character device"):
                RadarConfig.from_file("/dev/zero")
        assert main(["config", "show", str(fifo)]) == 2
        assert main(["capture", "info", str(tmp_path / "x.bin"), "--cfg", str(fifo)]) == 2
        assert time.perf_counter() - t0 < 10
    finally:
        signal.alarm(0)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all("is a FIFO" in e for e in err)
