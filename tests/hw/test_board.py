"""The board's CLI port: configure, answers, errors and timeouts, against fakes and the emulator."""

from __future__ import annotations

import time

import pytest

from fmcw.errors import HardwareError, ParameterError
from hw.board import PROMPT, Board, check_answer, config_lines

pytestmark = pytest.mark.timeout(60)


class ScriptedPort:
    """A serial-like fake demo: answers each line with ``reply(line)`` then the prompt."""

    def __init__(self, reply, banner=b""):
        self.reply = reply
        self.out = bytearray(banner)
        self.sent = []
        self.port = "scripted"

    def write(self, data):
        for line in bytes(data).decode().splitlines() or [""]:
            self.sent.append(line)
            answer = self.reply(line)
            if answer is not None:
                self.out += answer if isinstance(answer, bytes) else answer.encode()
        return len(data)

    @property
    def in_waiting(self):
        return len(self.out)

    def read(self, n):
        if not self.out:
            time.sleep(0.005)
            return b""
        chunk = bytes(self.out[:n])
        del self.out[:n]
        return chunk

    def reset_input_buffer(self):
        self.out.clear()


def _demo(line):
    if not line:
        return PROMPT
    name = line.split()[0]
    if name == "fooCfg":
        return f"{line}\r\n'{name}' is not recognized as a CLI command\r\n{PROMPT}"
    if name == "profileCfg" and "999" in line:
        return f"{line}\r\nError -1\r\n{PROMPT}"
    if name == "% comment":
        return f"{line}\r\nSkipped\r\n{PROMPT}"
    if name == "sensorStop":
        return f"{line}\r\nIgnored: Sensor is already stopped\r\nDone\r\n{PROMPT}"
    return f"{line}\r\nDone\r\n{PROMPT}"


def test_configure_sends_stop_flush_lines_start():
    port = ScriptedPort(_demo, banner=b"old junk " + PROMPT.encode())
    board = Board(port)
    lines = ["channelCfg 15 3 0", "adcCfg 2 1", "frameCfg 0 1 128 0 50 1 0"]
    done = board.configure("% header\nsensorStop\n" + "\n".join(lines) + "\n\nsensorStart\n", start=True)
    assert [line for line, _ in done] == ["sensorStop", "flushCfg"] + lines + ["sensorStart"]
    assert port.sent[0] == ""  # the sync line
    assert "Ignored" in done[0][1]


def test_configure_a_radar_config():
    from fmcw.config import RadarConfig

    cfg = RadarConfig.default()
    port = ScriptedPort(_demo)
    Board(port).configure(cfg)
    sent = [s for s in port.sent if s]
    assert sent[:2] == ["sensorStop", "flushCfg"]
    assert sent[2:] == config_lines(cfg)
    assert "sensorStart" not in sent and not any(s.startswith("%") for s in sent)


@pytest.mark.parametrize("line, match", [
    ("profileCfg 0 999", r"profileCfg 0 999.*failed.*Error -1"),
    ("fooCfg 1 2", r"fooCfg 1 2.*not known to this firmware.*not recognized"),
])
def test_errors_name_the_line_and_quote_the_answer(line, match):
    board = Board(ScriptedPort(_demo))
    with pytest.raises(HardwareError, match=match):
        board.command(line)


def test_configure_stops_at_first_error():
    port = ScriptedPort(_demo)
    board = Board(port)
    with pytest.raises(HardwareError, match="profileCfg 0 999"):
        board.configure(["channelCfg 15 3 0", "profileCfg 0 999", "frameCfg 0 1 128 0 50 1 0"])
    assert "frameCfg 0 1 128 0 50 1 0" not in port.sent


def test_skipped_and_missing_done_are_errors():
    with pytest.raises(HardwareError, match="Skipped"):
        check_answer("x", "x\nSkipped")
    with pytest.raises(HardwareError, match="no 'Done'"):
        check_answer("x", "x\nsomething else")
    check_answer("sensorStop", "sensorStop\nIgnored: Sensor is already stopped\n\nDone")


def test_garbage_on_the_serial_line_is_an_error_not_a_hang():
    board = Board(ScriptedPort(lambda line: PROMPT if not line else b"\xff\xfe\x00garbage\xc3Done" + PROMPT.encode()))
    t0 = time.monotonic()
    with pytest.raises(HardwareError, match="no 'Done'"):
        board.command("flushCfg")
    assert time.monotonic() - t0 < 30  # hang guard


def test_endless_garbage_without_prompt_times_out():
    class Noise(ScriptedPort):
        def read(self, n):
            return b"\x00\x01noise" * 10

    port = Noise(lambda line: None)
    t0 = time.monotonic()
    with pytest.raises(HardwareError, match="no prompt"):
        Board(port, timeout_s=0.3)
    assert time.monotonic() - t0 < 30  # hang guard (the timeouts are 0.3 s)


def test_silent_board_times_out_with_a_clear_message():
    import serial

    loop = serial.serial_for_url("loop://", timeout=0.02)  # echoes, never prompts
    t0 = time.monotonic()
    with pytest.raises(HardwareError, match=r"no prompt 'mmwDemo:/>' within 0.3 s.*CLI port"):
        Board(loop, timeout_s=0.3)
    assert time.monotonic() - t0 < 30  # hang guard (the timeouts are 0.3 s)
    board = Board(loop, timeout_s=0.2, start_timeout_s=0.3, sync=False)
    t0 = time.monotonic()
    with pytest.raises(HardwareError, match="within 0.3 s after 'sensorStart'"):
        board.sensor_start()
    assert time.monotonic() - t0 < 30  # hang guard (the timeouts are 0.3 s)
    loop.close()


def test_a_blocking_serial_object_cannot_hang_the_board():
    import serial

    loop = serial.serial_for_url("loop://")  # timeout None: read() would block forever
    t0 = time.monotonic()
    with pytest.raises(HardwareError, match="no prompt"):
        Board(loop, timeout_s=0.3)
    assert time.monotonic() - t0 < 30 and loop.timeout is not None  # hang guard: read() would block forever
    loop.close()


def test_empty_command_and_bad_timeouts():
    board = Board(ScriptedPort(_demo))
    with pytest.raises(ParameterError):
        board.command("   ")
    with pytest.raises(ParameterError):
        Board(ScriptedPort(_demo), timeout_s=0)


def test_open_a_missing_port():
    with pytest.raises(HardwareError, match="cannot open serial port"):
        Board("/dev/does-not-exist-fmcw")


# ----------------------------------------------------------------- against the emulator


@pytest.fixture()
def emulated():
    from hw.emulator import EmulatedBoard

    with EmulatedBoard(scene="point", realtime=True) as emu:
        yield emu


def test_configure_the_emulated_board(emulated):
    from fmcw.config import RadarConfig

    cfg = RadarConfig.default()
    seen = []
    with Board(emulated.cli_port) as board:
        board.configure(cfg, start=True, on_line=lambda line, answer: seen.append((line, answer)))
        assert emulated.running and emulated.cfg == cfg
        status = board.query_demo_status()
        assert status["data_baud"] == 921600 and status["sensor_state"] != 0
        assert board.version()["mmwave_sdk_version"].startswith("03.05")
        board.sensor_stop()
        assert not emulated.running
    assert seen[0] == ("sensorStop", "Ignored: Sensor is already stopped\nDone")
    assert all(answer.endswith("Done") for _, answer in seen)


def test_emulated_board_rejects_what_radarconfig_rejects(emulated):
    with Board(emulated.cli_port, start_timeout_s=2.0) as board:
        with pytest.raises(HardwareError, match=r"profileCfg 0 60 7.*failed.*Error"):
            board.command("profileCfg 0 60 7 7 57.14 0 0 70 1 256 5209 0 0 30 9")
        with pytest.raises(HardwareError, match="not known"):
            board.command("notACommand 1")
        with pytest.raises(HardwareError, match="sensorStart.*Error"):
            board.sensor_start()  # nothing configured


class _FailingPort(ScriptedPort):
    """Answers normally until ``fail_after`` writes, then raises what pyserial raises."""

    def __init__(self, exc, fail_after=1, on="write"):
        super().__init__(_demo)
        self.exc, self.fail_after, self.on, self.writes = exc, fail_after, on, 0

    def write(self, data):
        self.writes += 1
        if self.on == "write" and self.writes > self.fail_after:
            raise self.exc
        return super().write(data)

    def read(self, n):
        if self.on == "read" and self.writes > self.fail_after:
            raise self.exc
        return super().read(n)


@pytest.mark.parametrize("exc, on", [
    ("timeout", "write"),              # pyserial's write timeout (a full output buffer, a stalled USB UART)
    ("serial", "read"),                # the device vanished while reading (USB unplugged)
    (OSError(5, "Input/output error"), "write"),
])
def test_port_failures_are_hardware_errors(exc, on):
    import serial

    exc = {"timeout": serial.SerialTimeoutException("Write timeout"),
           "serial": serial.SerialException("device reports readiness to read but returned no data")}.get(exc, exc)
    board = Board(_FailingPort(exc, fail_after=1, on=on))  # the sync's empty line goes through
    with pytest.raises(HardwareError, match=r"'sensorStop'.*(failed|Write timeout|no data|Input/output)") as err:
        board.sensor_stop()
    assert err.value.__cause__ is exc
