"""The DCA1000 control client: commands over UDP 4096 and their replies (:class:`DCA1000`).

Part of :mod:`hw.dca1000` (which re-exports every public name); the protocol is described there.
"""

from __future__ import annotations

import socket
import time

from fmcw.errors import HardwareError, ParameterError

from .protocol import (
    CONFIG_PORT,
    DCA_REPLY_PORT,
    DEFAULT_DCA_IP,
    DEFAULT_HOST_IP,
    PACKET_SIZE,
    _cfg_bits,
    _cfg_lanes,
    _name,
    async_status_names,
    Command,
    decode_reply,
    encode_command,
    fpga_config_payload,
    FpgaVersion,
    record_config_payload,
)


# =========================================================================== control


class DCA1000:
    """Control of a DCA1000EVM.

    Parameters
    ----------
    dca_ip : str
        The card's address (192.168.33.180 as shipped).
    host_ip : str
        This computer's address on the card's network (192.168.33.30 as
        shipped); the control socket binds there.
    config_port : int
        The card's control port.
    host_config_port : int
        Local control port (the card replies to 4096; 0 picks a free one,
        for emulators).
    timeout_s : float
        Longest wait for each reply.
    retries : int
        Times a command is re-sent after a timeout before giving up.

    Attributes
    ----------
    reply_address : (str, int) or None
        Where the card's last reply came from (port 1024 on a real card,
        which sends its ADC data from there too); datagrams from any other
        address than ``dca_ip`` are not replies and are counted in
        ``stale_replies``.
    """

    def __init__(self, dca_ip: str = DEFAULT_DCA_IP, host_ip: str = DEFAULT_HOST_IP, *,
                 config_port: int = CONFIG_PORT, host_config_port: int = CONFIG_PORT,
                 timeout_s: float = 1.0, retries: int = 1):
        if timeout_s <= 0:
            raise ParameterError(f"timeout_s = {timeout_s} is outside the allowed range (0, inf)")
        if retries < 0:
            raise ParameterError(f"retries = {retries} is outside the allowed range [0, inf)")
        self.dca_address = (dca_ip, int(config_port))
        self.reply_address = None
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self.async_status = []  # status words of unsolicited 0x0A packets
        self.stale_replies = 0
        self.log = []  # (command name, payload hex, status)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host_ip, int(host_config_port)))
        except OSError as exc:
            self.sock.close()
            raise HardwareError(
                f"cannot bind the DCA1000 control socket to {host_ip}:{host_config_port} ({exc}); "
                f"give this computer the address {host_ip} on the card's network, or pass host_ip") from exc
        self.host_address = self.sock.getsockname()
        try:
            self._dca_ip = socket.gethostbyname(dca_ip)
        except OSError as exc:
            self.sock.close()
            raise HardwareError(f"dca_ip = {dca_ip!r} is not an IPv4 address or known host name ({exc})") from exc

    @property
    def data_source(self) -> tuple:
        """The address the card's ADC data comes from: that of its replies (port 1024 before any reply)."""
        return self.reply_address or (self._dca_ip, DCA_REPLY_PORT)

    def close(self) -> None:
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def command(self, code: int, payload: bytes = b"", *, check: bool = True) -> int:
        """Send one command and return the reply's status.

        Raises :class:`HardwareError` on a timeout (after ``retries``) and,
        with ``check``, on a non-zero status.
        """
        packet = encode_command(code, payload)
        name = _name(code)
        for attempt in range(self.retries + 1):
            self.sock.sendto(packet, self.dca_address)
            deadline = time.monotonic() + self.timeout_s
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self.sock.settimeout(remaining)
                try:
                    data, addr = self.sock.recvfrom(2048)
                except socket.timeout:
                    break
                if addr[0] != self._dca_ip:
                    self.stale_replies += 1  # not from the card
                    continue
                try:
                    reply = decode_reply(data)
                except HardwareError:
                    self.stale_replies += 1
                    continue
                self.reply_address = addr
                if reply.code == code:
                    self.log.append((name, payload.hex(), reply.status))
                    if check and reply.status != 0:
                        raise HardwareError(
                            f"DCA1000 at {self.dca_address[0]}:{self.dca_address[1]}: {name} failed "
                            f"with status {reply.status} (0x{reply.status:04x})")
                    return reply.status
                if reply.code == Command.SYSTEM_STATUS:
                    self.async_status.append(reply.status)
                else:
                    self.stale_replies += 1
        raise HardwareError(
            f"DCA1000 at {self.dca_address[0]}:{self.dca_address[1]} did not answer {name} within "
            f"{self.timeout_s:g} s ({self.retries + 1} tries); check the Ethernet cable, that this computer "
            f"is {self.host_address[0]} on the card's network, the card's power and its SW2 switch settings")

    # named commands --------------------------------------------------------
    def system_aliveness(self) -> None:
        """Check that the card answers."""
        self.command(Command.SYSTEM_ALIVENESS)

    def read_fpga_version(self) -> FpgaVersion:
        return FpgaVersion.from_status(self.command(Command.READ_FPGA_VERSION, check=False))

    def system_status(self) -> list:
        """Names of the bits set in the card's status word (empty when all is well)."""
        return async_status_names(self.command(Command.SYSTEM_STATUS, check=False))

    def configure_fpga(self, cfg=None, *, lanes: int | None = None, adc_bits: int | None = None,
                       log_mode: str = "raw", lvds_timeout_s: int = 30) -> None:
        """*Configure FPGA*, lane count and sample format from ``cfg`` unless given."""
        self.command(Command.CONFIG_FPGA, fpga_config_payload(
            _cfg_lanes(cfg, lanes), _cfg_bits(cfg, adc_bits), log_mode=log_mode, lvds_timeout_s=lvds_timeout_s))

    def configure_record(self, packet_delay_us: float = 25.0, packet_size: int = PACKET_SIZE) -> None:
        """*Configure record*: packet size and inter-packet delay."""
        self.command(Command.CONFIG_RECORD, record_config_payload(packet_delay_us, packet_size))

    def start_record(self) -> None:
        self.command(Command.RECORD_START)

    def stop_record(self) -> None:
        self.command(Command.RECORD_STOP)

    def reset_fpga(self) -> None:
        self.command(Command.RESET_FPGA)

    def reset_radar(self) -> None:
        self.command(Command.RESET_RADAR)

    def setup(self, cfg=None, *, lanes=None, adc_bits=None, packet_delay_us: float = 25.0,
              reset: bool = True) -> FpgaVersion:
        """Aliveness, reset FPGA, FPGA version, configure FPGA and record; returns the version.

        The order of TI's DCA1000EVM CLI (and of a real capture session).
        """
        self.system_aliveness()
        if reset:
            self.reset_fpga()
        version = self.read_fpga_version()
        self.configure_fpga(cfg, lanes=lanes, adc_bits=adc_bits)
        self.configure_record(packet_delay_us)
        return version


# =========================================================================== data
