"""fmcw.config: the schema states each field once (TI unit, SI scale, type, range); the resolved profile.

Round trips go through text: SI value in (``Command.with_si`` / ``RadarConfig.replace``), TI-unit text
out (checked against TI's own units: MHz/us, GHz, us, ksps, ms), parsed again, SI value back.
"""

from __future__ import annotations

import dataclasses
import math
import operator
import pickle
import timeit
import warnings
from dataclasses import FrozenInstanceError

import numpy as np
import pytest

from fmcw.config import ConfigWarning, RadarConfig, _schema, codec
from fmcw.config.codec import Command, parse_commands
from fmcw.config import radar, resolved
from fmcw.errors import ConfigError

#: SI suffix a field's name must carry for its TI unit
SUFFIX = {"GHz": "_hz", "MHz": "_hz", "MHz/us": "_hz_per_s", "ksps": "_hz", "us": "_s", "ms": "_s", "m": "_m",
          "deg": "_deg"}


def _syntaxes():
    for name, syntaxes in _schema.COMMANDS.items():
        for syntax in syntaxes:
            if syntax.fields:
                yield name, syntax


def _fixed(syntax):
    return syntax.fields if syntax.repeat_from is None else syntax.fields[:syntax.repeat_from]


def _inside(f, where=0.5):
    """A TI value inside the field's range (``where`` of the way from low to high), of its kind."""
    lo = -3.0 if f.low is None else f.low
    hi = 7.0 if f.high is None else min(f.high, lo + 1000.0)
    v = lo + where * (hi - lo)
    if f.kind == "float":
        return round(v, 3)
    return int(round(v))


def test_every_field_states_unit_scale_type_range_and_si_name():
    seen = 0
    for name, syntax in _syntaxes():
        names = [f.si for f in _fixed(syntax)]
        assert len(set(names)) == len(names), (name, names)  # SI names identify a field
        for f in syntax.fields:
            seen += 1
            assert f.kind in ("int", "float", "int0"), (name, f)
            assert f.unit in _schema.UNITS, (name, f)
            assert f.low is None or f.high is None or f.low <= f.high, (name, f)
            assert f.si.isidentifier() and f.si == f.si.lower(), (name, f)
            if f.unit in SUFFIX:
                assert f.si.endswith(SUFFIX[f.unit]), (name, f.name, f.si)
            power = _schema.UNITS[f.unit][0]
            assert f.to_si(1.0) == pytest.approx(10.0 ** power, rel=1e-15)
    assert seen > 100


@pytest.mark.parametrize("where", [0.0, 0.37, 1.0])
def test_every_field_round_trips_si_in_ti_text_out_si_back(where):
    for name, syntax in _syntaxes():
        fields = syntax.fields
        base = tuple(_inside(f) for f in fields)
        for i, f in enumerate(_fixed(syntax)):
            ti = _inside(f, where)
            si = f.to_si(ti)
            c = Command(name, base, syntax.dialect).with_si(**{f.si: si})
            assert c.args[i] == ti, (name, f.name, c.args[i], ti)
            text = c.to_line()
            (parsed,), notes = parse_commands(text, "<rt>", strict=True)
            assert notes == []
            assert parsed == c and parsed.to_line() == text, (name, f.name)
            token = text.split()[1 + i]
            number = int(token, 0) if f.kind == "int0" else float(token)
            assert number == pytest.approx(ti, rel=1e-12, abs=1e-12), (name, f.name, token)
            back = parsed.si(f.name)
            assert back == pytest.approx(si, rel=1e-12, abs=1e-15), (name, f.name)
            assert parsed.to_si()[f.si] == back


# SI value in -> the token TI's units give (TI mmWave SDK user guide: startFreq GHz, idleTime/adcStartTime/
# rampEndTime/txStartTime us, freqSlopeConst MHz/us, digOutSampleRate ksps, framePeriodicity ms)
TI_TEXT = [
    ("profileCfg", "slope_hz_per_s", 21.002e12, "21.002"),
    ("profileCfg", "slope_hz_per_s", 60.012e12, "60.012"),
    ("profileCfg", "start_frequency_hz", 77.5e9, "77.5"),
    ("profileCfg", "idle_time_s", 7e-6, "7"),
    ("profileCfg", "adc_start_time_s", 6.4e-6, "6.4"),
    ("profileCfg", "ramp_end_time_s", 57.14e-6, "57.14"),
    ("profileCfg", "tx_start_time_s", -1e-6, "-1"),
    ("profileCfg", "sample_rate_hz", 5.209e6, "5209"),
    ("profileCfg", "n_samples", 256, "256"),
    ("chirpCfg", "start_frequency_var_hz", 1.5e6, "1.5"),
    ("chirpCfg", "slope_var_hz_per_s", 0.25e12, "0.25"),
    ("chirpCfg", "idle_time_var_s", 2e-6, "2"),
    ("frameCfg", "period_s", 0.0333, "33.3"),
    ("frameCfg", "trigger_delay_s", 0.0, "0"),
    ("subFrameCfg", "burst_period_s", 0.1, "100"),
    ("advFrameCfg", "trigger_delay_s", 0.002, "2"),
]


@pytest.mark.parametrize("name, si, value, token", TI_TEXT)
def test_si_values_are_written_in_tis_units(name, si, value, token):
    syntax = _schema.COMMANDS[name][-1]
    c = Command(name, tuple(_inside(f) for f in syntax.fields), syntax.dialect).with_si(**{si: value})
    i = [f.si for f in syntax.fields].index(si)
    assert c.to_line().split()[1 + i] == token


REPLACED = [  # keyword, SI value, command, field index in the default profile's line, the TI text expected
    ("n_samples", 64, "profileCfg", 9, "64"),
    ("sample_rate_hz", 3e6, "profileCfg", 10, "3000"),
    ("slope_hz_per_s", 21.002e12, "profileCfg", 7, "21.002"),
    ("start_frequency_hz", 77.2e9, "profileCfg", 1, "77.2"),
    ("idle_time_s", 10e-6, "profileCfg", 2, "10"),
    ("adc_start_time_s", 5.5e-6, "profileCfg", 3, "5.5"),
    ("ramp_end_time_s", 60e-6, "profileCfg", 4, "60"),
    ("tx_start_time_s", 2e-6, "profileCfg", 8, "2"),
    ("n_loops", 16, "frameCfg", 2, "16"),
    ("n_frames", 10, "frameCfg", 3, "10"),
    ("frame_period_s", 0.1, "frameCfg", 4, "100"),
]


@pytest.mark.parametrize("key, value, command, index, token", REPLACED)
def test_replace_writes_ti_units_and_reads_back_si(key, value, command, index, token):
    cfg = RadarConfig.default().replace(**{key: value})
    line = next(ln for ln in cfg.to_text().splitlines() if ln.startswith(command + " "))
    assert line.split()[1 + index] == token, line
    again = RadarConfig.from_text(cfg.to_text(), warn=False)
    assert again == cfg
    assert _part_value(again, key) == pytest.approx(value, rel=1e-12)


def test_replace_refuses_values_an_integer_field_cannot_hold():
    cfg = RadarConfig.default()
    with pytest.raises(ConfigError, match=r"n_samples = 64.5 is not a whole number") as info:
        cfg.replace(n_samples=64.5)
    assert (info.value.command, info.value.field) == ("profileCfg", "numAdcSamples")
    with pytest.raises(ConfigError, match=r"sample_rate_hz = 2500500.0 is not a whole number of ksps"):
        cfg.replace(sample_rate_hz=2.5005e6)
    with pytest.raises(ConfigError, match=r"frame_period_s = nan is not a finite number"):
        cfg.replace(frame_period_s=math.nan)
    with pytest.raises(ConfigError, match=r"n_loops = 'many' is not a number"):
        cfg.replace(n_loops="many")


def test_with_si_names_the_fields_it_knows():
    c = Command("frameCfg", (0, 1, 128, 0, 50.0, 1, 0.0), "any")
    with pytest.raises(KeyError, match="no field with SI name 'frame_period'"):
        c.with_si(frame_period=0.1)
    with pytest.raises(KeyError, match="not a known command"):
        Command("myCmd", ("1",)).with_si(x=1)


# --------------------------------------------------------------- real files


def _quiet(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        return RadarConfig.from_file(path)


def test_real_profiles_convert_like_tis_units(data_dir):
    """The SI quantities equal the raw TI tokens of the file times TI's unit (read here with float())."""
    paths = sorted((data_dir / "cfg").rglob("*.cfg")) + sorted((data_dir / "pcap").glob("*.cfg"))
    if not paths:
        pytest.skip(f"no .cfg files under {data_dir}")
    checked = 0
    for path in paths:
        cfg = _quiet(path)
        if cfg.is_advanced:
            continue
        lines = [ln.split() for ln in path.read_text(encoding="latin-1").splitlines() if ln.strip()]
        profile = [t for t in lines if t[0] == "profileCfg" and int(t[1]) == cfg.profile.profile_id][-1]
        frame = [t for t in lines if t[0] == "frameCfg"][-1]
        assert cfg.start_frequency_hz == pytest.approx(float(profile[2]) * 1e9, rel=1e-12), path
        assert cfg.idle_time_s == pytest.approx(float(profile[3]) * 1e-6, rel=1e-12), path
        assert cfg.ramp_end_time_s == pytest.approx(float(profile[5]) * 1e-6, rel=1e-12), path
        assert cfg.slope_hz_per_s == pytest.approx(float(profile[8]) * 1e12, rel=1e-12), path
        assert cfg.sample_rate_hz == pytest.approx(float(profile[11]) * 1e3, rel=1e-12), path
        assert cfg.n_samples == int(profile[10])
        assert cfg.frame_period_s == pytest.approx(float(frame[5]) * 1e-3, rel=1e-12), path
        assert cfg.n_loops == int(frame[3])
        checked += 1
    assert checked >= 10


# ------------------------------------------------------------ resolved once


def _part_value(cfg, key):
    """The field ``key`` of the first part that has it (timing, adc, sweep): where replace() keywords read back."""
    part = next(p for p in (cfg.timing, cfg.adc, cfg.sweep) if key in {f.name for f in dataclasses.fields(p)})
    return getattr(part, key)


def _readable_names():
    """Every name a profile answers: its parts, typed views, the summary aliases and each part's fields."""
    names = list(radar._RESOLVED_NAMES) + list(radar.ALIASES)
    for part, kind in resolved.PART_TYPES.items():
        names += [f"{part}.{f.name}" for f in dataclasses.fields(kind)]
    return names


def test_parts_are_computed_at_construction_and_never_re_parse(monkeypatch, data_file):
    cfgs = [RadarConfig.default(), _quiet(data_file("cfg/ti_mmwave_rospkg/1443es1_mid_range_3d.cfg")),
            _quiet(data_file("cfg/ti_sdk_3_5/xwr16xx_profile_advanced_subframe.cfg"))]
    names = _readable_names()
    expected = [{name: _value_or_error(c, name) for name in names} for c in cfgs]

    def refuse(*args, **kwargs):
        raise AssertionError("parsing or resolving after construction")

    # nothing reads a command, a syntax or the text once the profile is built
    monkeypatch.setattr(codec, "_tokens_of_text", refuse)
    monkeypatch.setattr(_schema, "lookup_syntax", refuse)
    monkeypatch.setattr(_schema, "field_names", refuse)
    monkeypatch.setattr(Command, "__getitem__", refuse)
    monkeypatch.setattr(resolved._Index, "__init__", refuse)
    for cfg, values in zip(cfgs, expected):
        for name in names:
            got = _value_or_error(cfg, name)
            if isinstance(got, np.ndarray):
                np.testing.assert_array_equal(got, values[name])
            else:
                assert got == values[name], name
    cfg = cfgs[0]
    state = set(vars(cfg))
    assert set(resolved.PARTS) <= state  # the parts are what the instance holds ...
    assert not state & set(radar.ALIASES)  # ... not flat copies of their fields
    assert cfg.range_resolution_m is cfg.sweep.range_resolution_m and cfg.n_loops == cfg.tdm.n_loops


def test_every_summary_key_is_one_field_of_one_part():
    cfg = RadarConfig.default()
    assert set(radar.ALIASES) | {"n_frames"} == set(RadarConfig.SUMMARY_KEYS)
    for name, part in radar.ALIASES.items():
        assert getattr(cfg, name) == getattr(getattr(cfg, part), name), name


def _value_or_error(cfg, name):
    try:
        return operator.attrgetter(name)(cfg)
    except ConfigError as exc:
        return ("error", str(exc))


def test_a_resolved_profile_is_frozen():
    cfg = RadarConfig.default()
    with pytest.raises(FrozenInstanceError, match="frozen"):
        cfg.n_loops = 3
    with pytest.raises(FrozenInstanceError):
        del cfg.source
    with pytest.raises(ValueError, match="read-only"):
        cfg.processing.rx_phase_comp[0] = 2.0
    with pytest.raises(AttributeError, match="no attribute 'n_chirps'"):
        cfg.n_chirps
    assert cfg.n_loops == 128


def test_attribute_access_costs_a_lookup_not_a_scan():
    cfg = RadarConfig.default()
    # before the split these rescanned the commands: 4-110 us each; now a part (a dict lookup) or its field
    for name in ("tx_order", "processing", "frame_bytes", "n_loops", "max_velocity_mps", "complex_adc"):
        per = min(timeit.repeat(f"cfg.{name}", globals={"cfg": cfg}, number=2000, repeat=5)) / 2000
        assert per < 1e-6, (name, per)


def test_refused_quantities_raise_each_time_and_survive_pickling(data_file):
    cfg = _quiet(data_file("cfg/ti_sdk_3_5/xwr16xx_profile_advanced_subframe.cfg"))
    for _ in range(2):
        with pytest.raises(ConfigError, match="advanced frame config not supported for processing") as info:
            cfg.range_resolution_m
        assert info.value.command == "advFrameCfg"
    again = pickle.loads(pickle.dumps(cfg))
    assert again == cfg and again.warnings == cfg.warnings and again.source == cfg.source
    with pytest.raises(ConfigError, match="advanced frame config"):
        again.n_loops
    default = RadarConfig.default()
    copy = pickle.loads(pickle.dumps(default))
    assert copy == default and copy.device == "xwr16xx" and copy.max_range_m == default.max_range_m
