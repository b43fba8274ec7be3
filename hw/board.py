"""The board's CLI port: configure a TI mmWave demo and start or stop it.

The out-of-box demo (SDK 2.x/3.x) reads one command per line on its CLI UART
(115200 baud) and answers each with the command echoed, optional messages
(``Debug: ...``, ``Ignored: Sensor is already stopped``), then ``Done`` on
success or ``Error N`` on failure, and finally its prompt ``mmwDemo:/>``.
Unknown commands get ``'xyz' is not recognized as a CLI command`` and comment
lines ``Skipped``. :class:`Board` sends one line at a time, waits for the
prompt, and turns every answer other than ``Done`` (and every timeout) into a
:class:`fmcw.errors.HardwareError` that names the line and quotes the answer.

The port may be a device path or pyserial URL (``/dev/ttyACM0``, ``COM3``,
``loop://``, ``socket://host:port``), or any object with ``write(bytes)`` and
``read(n)`` that returns ``b""`` after a timeout (a :class:`serial.Serial`, a
pseudo-terminal of :mod:`hw.emulator`, a test double).

Examples
--------
>>> class Echo:                       # a minimal serial-like object: a fake demo
...     def __init__(self): self.out = b""
...     def write(self, data):
...         self.out += data.rstrip(b"\\n") + b"\\r\\nDone\\r\\nmmwDemo:/>"
...         return len(data)
...     def read(self, n):
...         chunk, self.out = self.out[:n], self.out[n:]
...         return chunk
>>> board = Board(Echo(), sync=False)
>>> board.command("flushCfg")
'Done'
"""

from __future__ import annotations

import re
import time

from fmcw.errors import HardwareError, ParameterError

__all__ = [
    "CLI_BAUD",
    "DATA_BAUD",
    "PROMPT",
    "Board",
    "config_lines",
    "open_serial",
    "check_answer",
    "port_errors",
]

#: Default baud rate of the CLI UART.
CLI_BAUD = 115200
#: Default baud rate of the data UART.
DATA_BAUD = 921600
#: The demo's prompt.
PROMPT = "mmwDemo:/>"

#: Commands that :meth:`Board.configure` sends itself, around the profile.
_CONTROL = {"sensorStop", "flushCfg", "sensorStart"}

_ERROR_RE = re.compile(r"^\s*Error\b", re.IGNORECASE)
_NOT_RECOGNIZED_RE = re.compile(r"not recogni[sz]ed", re.IGNORECASE)
_SKIPPED_RE = re.compile(r"^\s*Skipped\b", re.IGNORECASE)
_DONE_RE = re.compile(r"^\s*Done\s*$")


def open_serial(port, baudrate: int, timeout_s: float):
    """Open ``port`` (path or pyserial URL) or pass a serial-like object through.

    An object passed in with a blocking read (``timeout`` None or over 0.5 s)
    gets ``timeout = timeout_s``, so that no read can hang.
    """
    if not isinstance(port, str):
        current = getattr(port, "timeout", 0.0)
        if current is None or current > 0.5:
            try:
                port.timeout = timeout_s
            except (AttributeError, ValueError):
                pass
        return port
    import serial  # pyserial: only hw imports it

    try:
        # reads poll (timeout_s); a write gets at least 2 s: pyserial raises a write
        # timeout whenever a write took longer in wall time, even a complete one by
        # a process that was merely descheduled on a loaded machine
        return serial.serial_for_url(port, baudrate=baudrate, timeout=timeout_s,
                                     write_timeout=max(timeout_s, 2.0))
    except (serial.SerialException, ValueError, OSError) as exc:
        raise HardwareError(f"cannot open serial port {port!r} at {baudrate} baud: {exc}") from exc


def port_errors() -> tuple:
    """Exceptions a serial port raises on I/O: pyserial's (write timeouts included) and OSError."""
    try:
        import serial
    except ImportError:  # a serial-like object without pyserial installed
        return (OSError,)
    return (serial.SerialException, OSError)


def config_lines(cfg) -> list:
    """The profile commands of ``cfg`` (a RadarConfig, text, or lines), without comments.

    ``sensorStop``, ``flushCfg`` and ``sensorStart`` are left out: the caller
    sends those itself.

    Examples
    --------
    >>> config_lines("% comment\\nsensorStop\\nflushCfg\\nchannelCfg 15 3 0\\n\\nsensorStart\\n")
    ['channelCfg 15 3 0']
    """
    if hasattr(cfg, "to_text"):
        text = cfg.to_text()
    elif isinstance(cfg, str):
        text = cfg
    else:
        text = "\n".join(cfg)
    out = []
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("%"):
            continue
        if line.split()[0] in _CONTROL:
            continue
        out.append(" ".join(line.split()))
    return out


def check_answer(line: str, answer: str, port_name: str = "board") -> None:
    """Raise :class:`HardwareError` unless ``answer`` to ``line`` reports success.

    Examples
    --------
    >>> check_answer("frameCfg 0 1 16 0 100 1 0", "frameCfg 0 1 16 0 100 1 0\\nDone")
    >>> check_answer("profileCfg 0 99", "Error -1")
    Traceback (most recent call last):
    ...
    fmcw.errors.HardwareError: board: command 'profileCfg 0 99' failed: the board answered 'Error -1'
    """
    lines = [ln.strip() for ln in answer.replace("\r", "\n").split("\n") if ln.strip()]
    quoted = " | ".join(lines) if lines else "(nothing)"
    for ln in lines:
        if _NOT_RECOGNIZED_RE.search(ln):
            raise HardwareError(f"{port_name}: command {line!r} is not known to this firmware: "
                                f"the board answered {quoted!r}")
    for ln in lines:
        if _ERROR_RE.match(ln) or _SKIPPED_RE.match(ln):
            raise HardwareError(f"{port_name}: command {line!r} failed: the board answered {quoted!r}")
    if not any(_DONE_RE.match(ln) for ln in lines):
        raise HardwareError(f"{port_name}: command {line!r} got no 'Done': the board answered {quoted!r}")


class Board:
    """A TI mmWave demo's CLI port.

    Parameters
    ----------
    port : str or serial-like
        Device path, pyserial URL, or an open serial-like object.
    baudrate : int
        CLI baud rate (115200 for the TI demos).
    timeout_s : float
        Longest wait for the prompt after a command (``sensorStart`` gets
        ``start_timeout_s``).
    start_timeout_s : float
        Longest wait after ``sensorStart`` (it runs the RF calibration).
    sync : bool
        Send an empty line first and wait for the prompt, so that what the
        board printed before (boot banner, an old prompt) is not taken for an
        answer; raises :class:`HardwareError` when no prompt comes.
    prompt : str
        The demo's prompt, ``mmwDemo:/>``.
    """

    def __init__(self, port, *, baudrate: int = CLI_BAUD, timeout_s: float = 2.0,
                 start_timeout_s: float = 10.0, sync: bool = True, prompt: str = PROMPT):
        if timeout_s <= 0 or start_timeout_s <= 0:
            raise ParameterError(f"timeout_s = {timeout_s}, start_timeout_s = {start_timeout_s}: "
                                 "both must be in the allowed range (0, inf)")
        self._owns = isinstance(port, str)
        self.name = port if isinstance(port, str) else (getattr(port, "port", None) or getattr(port, "name", None) or "board")
        self.serial = open_serial(port, baudrate, min(0.05, timeout_s))
        self.timeout_s = float(timeout_s)
        self.start_timeout_s = float(start_timeout_s)
        self.prompt = prompt
        self._prompt_bytes = prompt.encode("ascii")
        self.log = []  # (line, answer) of every command sent
        if sync:
            self.sync()

    # ------------------------------------------------------------------ plumbing
    def close(self) -> None:
        if self._owns and hasattr(self.serial, "close"):
            self.serial.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _read_until_prompt(self, timeout_s: float, what: str) -> str:
        deadline = time.monotonic() + timeout_s
        buf = bytearray()
        while True:
            idx = buf.find(self._prompt_bytes)
            if idx >= 0:
                # anything after the prompt belongs to the next exchange; the
                # demo prints nothing there, so drop it
                return buf[:idx].decode("ascii", errors="replace")
            if time.monotonic() >= deadline:
                text = buf.decode("ascii", errors="replace").strip()
                raise HardwareError(
                    f"{self.name}: no prompt {self.prompt!r} within {timeout_s:g} s after {what}; "
                    f"the board answered {text or '(nothing)'!r}. Is this the CLI port, is the demo "
                    "running, is the baud rate right?")
            try:
                waiting = getattr(self.serial, "in_waiting", 0) or 0
                chunk = self.serial.read(max(1, min(waiting, 4096)))
            except port_errors() as exc:
                raise HardwareError(f"{self.name}: reading the answer to {what} failed: {exc}") from exc
            if chunk:
                buf += chunk
                if len(buf) > 1 << 20:
                    raise HardwareError(f"{self.name}: more than 1 MiB of output without a prompt after {what}: "
                                        "is this the data port?")

    def _clear_input(self) -> None:
        reset = getattr(self.serial, "reset_input_buffer", None)
        if reset is not None:
            try:
                reset()
            except port_errors() as exc:
                raise HardwareError(f"{self.name}: the serial port failed: {exc}") from exc

    def _send(self, data: bytes, what: str) -> None:
        """Write (and flush) ``data``; a port error or write timeout becomes a HardwareError."""
        try:
            self.serial.write(data)
            flush = getattr(self.serial, "flush", None)
            if flush is not None:
                flush()
        except port_errors() as exc:
            raise HardwareError(f"{self.name}: sending {what} failed: {exc} (is the port still connected, "
                                "is the board powered, does it read its CLI port?)") from exc

    def sync(self) -> None:
        """Send an empty line and wait for the prompt."""
        self._clear_input()
        self._send(b"\n", "an empty line")
        self._read_until_prompt(self.timeout_s, "an empty line")

    # ------------------------------------------------------------------ commands
    def raw(self, line: str, timeout_s: float | None = None) -> str:
        """Send ``line`` and return the answer (echo removed), without checking it."""
        line = " ".join(str(line).split())
        if not line:
            raise ParameterError("line = '' is empty; a command is required")
        self._clear_input()
        self._send(line.encode("ascii") + b"\n", repr(line))
        answer = self._read_until_prompt(self.timeout_s if timeout_s is None else timeout_s, repr(line))
        lines = [ln.strip() for ln in answer.replace("\r", "\n").split("\n")]
        lines = [ln for ln in lines if ln]
        if lines and " ".join(lines[0].split()) == line:
            lines = lines[1:]  # the echo
        text = "\n".join(lines)
        self.log.append((line, text))
        return text

    def command(self, line: str, timeout_s: float | None = None) -> str:
        """Send ``line``; return the answer; raise :class:`HardwareError` unless it ends in ``Done``."""
        answer = self.raw(line, timeout_s)
        check_answer(" ".join(str(line).split()), answer, self.name)
        return answer

    def sensor_stop(self) -> str:
        """``sensorStop`` (an already stopped sensor is fine)."""
        return self.command("sensorStop")

    def sensor_start(self, reconfigure: bool = True) -> str:
        """``sensorStart`` (``sensorStart 0`` restarts without reconfiguring, SDK 3.x)."""
        return self.command("sensorStart" if reconfigure else "sensorStart 0", self.start_timeout_s)

    def flush_cfg(self) -> str:
        return self.command("flushCfg")

    def configure(self, cfg, *, start: bool = False, on_line=None) -> list:
        """Send a profile: ``sensorStop``, ``flushCfg``, each command, then ``sensorStart`` if asked.

        Parameters
        ----------
        cfg : fmcw.config.RadarConfig or str or list of str
            The profile; comments and blank lines are not sent.
        start : bool
            Send ``sensorStart`` at the end.
        on_line : callable, optional
            Called as ``on_line(line, answer)`` after every command that
            succeeded (for printing progress).

        Returns
        -------
        list of (line, answer)
        """
        lines = ["sensorStop", "flushCfg"] + config_lines(cfg)
        if start:
            lines.append("sensorStart")
        done = []
        for line in lines:
            timeout = self.start_timeout_s if line.startswith("sensorStart") else None
            answer = self.command(line, timeout)
            done.append((line, answer))
            if on_line is not None:
                on_line(line, answer)
        return done

    def query_demo_status(self) -> dict:
        """``queryDemoStatus`` (SDK 3.x): ``{"sensor_state": int, "data_baud": int, ...}``.

        Raises :class:`HardwareError` when the firmware lacks the command.
        """
        answer = self.command("queryDemoStatus")
        out = {}
        for ln in answer.splitlines():
            key, sep, value = ln.partition(":")
            if not sep:
                continue
            key = key.strip().lower()
            value = value.strip()
            if "sensor state" in key:
                out["sensor_state"] = _int_or(value)
            elif "baud" in key:
                out["data_baud"] = _int_or(value)
            else:
                out[key.replace(" ", "_")] = value
        return out

    def version(self) -> dict:
        """``version``: the firmware's platform, SDK and RF firmware versions, as text fields."""
        answer = self.command("version")
        out = {}
        for ln in answer.splitlines():
            key, sep, value = ln.partition(":")
            if sep and key.strip():
                out[re.sub(r"[^a-z0-9]+", "_", key.strip().lower()).strip("_")] = value.strip()
        return out


def _int_or(text: str):
    try:
        return int(text.split()[0])
    except (ValueError, IndexError):
        return text
