"""Facts that every layer of the toolkit uses, stated once; this module imports nothing.

Physical constants in SI units, and the integer-size rules of the FFTs (TI's
demos size each FFT to the next power of two of its input).
"""

from __future__ import annotations

__all__ = ["SPEED_OF_LIGHT_MPS", "BOLTZMANN_J_PER_K", "DATA_PORT_MAGIC_WORD", "is_power_of_two", "next_power_of_two"]

#: Speed of light in vacuum, m/s (exact, SI).
SPEED_OF_LIGHT_MPS = 299_792_458.0

#: Boltzmann constant, J/K (exact, SI 2019).
BOLTZMANN_J_PER_K = 1.380649e-23

#: The magic word that starts every packet of a TI mmWave demo's data port (UART TLV output): the
#: uint16 words 0x0102, 0x0304, 0x0506, 0x0708, little-endian. Parsed by :mod:`hw.uart`; capture readers
#: recognise a data-port recording by it.
DATA_PORT_MAGIC_WORD = bytes([0x02, 0x01, 0x04, 0x03, 0x06, 0x05, 0x08, 0x07])


def is_power_of_two(n: int) -> bool:
    """Whether ``n`` is 1, 2, 4, 8, ...

    Examples
    --------
    >>> is_power_of_two(64), is_power_of_two(96), is_power_of_two(0)
    (True, False, False)
    """
    n = int(n)
    return n >= 1 and (n & (n - 1)) == 0


def next_power_of_two(n: int) -> int:
    """The smallest power of two ``>= n`` (1 for ``n <= 1``).

    Examples
    --------
    >>> next_power_of_two(100), next_power_of_two(128), next_power_of_two(0)
    (128, 128, 1)
    """
    n = int(n)
    return 1 if n <= 1 else 1 << (n - 1).bit_length()
