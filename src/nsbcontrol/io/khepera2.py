"""Khepera II over a serial line (SerCom ASCII protocol, pyserial); a Bluetooth link is a serial port.

A command is an upper-case letter and comma-separated integers ended by CR; the robot answers
with the lower-case letter, its values and CR LF. Every answer is checked (echo letter, field
count, integer range); a timeout or a garbled answer is retried ``retries`` times, counted, and
then raised as :class:`~nsbcontrol.errors.RobotIOError` naming the robot and the port.
"""

from __future__ import annotations

import termios
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from ..errors import RobotIOError
from ..robots.khepera2 import MAX_UNITS

#: Serial settings of the Khepera II: 8 data bits, no parity, 2 stop bits.
BAUDS = (9600, 19200, 38400, 57600, 115200)
#: One position-counter pulse, m.
PULSE = 0.08e-3
INT32 = (-(2**31), 2**31 - 1)
T = TypeVar("T")


@dataclass
class LinkStats:
    """How a link behaved: commands sent, retries, timeouts, garbled answers."""

    commands: int = 0
    retries: int = 0
    timeouts: int = 0
    garbled: int = 0


class Khepera2:
    """One Khepera II on ``port`` (``/dev/ttyUSB0``, ``/dev/rfcomm0``, a pty …)."""

    def __init__(self, port: str, baud: int = 115200, timeout: float = 0.1, retries: int = 2,
                 robot: int | None = None) -> None:
        import serial

        if baud not in BAUDS:
            raise RobotIOError(f"baud: expected one of {BAUDS}, got {baud}", robot, port)
        self.port, self.robot, self.retries = port, robot, retries
        self.stats = LinkStats()
        #: One exchange at a time on the line (the loop's sender thread and a stop may meet).
        self._lock = threading.Lock()
        #: A reply is owed: the last try timed out (a reply later than one more timeout is lost).
        self._owed = 0
        try:
            # exclusive: a second process (or a second robot of ROBOTS.yaml) on the port is refused
            self._serial = serial.Serial(port, baudrate=baud, bytesize=serial.EIGHTBITS,
                                         parity=serial.PARITY_NONE, stopbits=serial.STOPBITS_TWO,
                                         timeout=timeout, write_timeout=timeout, exclusive=True)
        except (serial.SerialException, OSError) as exc:
            raise RobotIOError(f"cannot open the port ({exc})", robot, port) from None

    # -- the protocol --------------------------------------------------------------------------
    def transact(self, letter: str, args: tuple[int, ...] = (), fields: int | None = 0,
                 bounds: tuple[int, int] = INT32) -> list[int]:
        """Send ``letter,args…`` and return the integer fields of the checked answer."""
        return self._exchange(letter, args, lambda parts: _integers(parts, fields, bounds))

    def transact_text(self, letter: str, args: tuple[int, ...] = (), fields: int | None = None) -> list[str]:
        """Send ``letter,args…`` and return the answer's fields as text (e.g. the version's
        ``5.02``)."""
        def check(parts: list[str]) -> list[str]:
            if fields is not None and len(parts) != fields:
                raise ValueError(f"expected {fields} values, got {len(parts)}")
            if any(not p or not p.isprintable() for p in parts):
                raise ValueError("an empty or unprintable field")
            return parts
        return self._exchange(letter, args, check)

    def _exchange(self, letter: str, args: tuple[int, ...], parse: Callable[[list[str]], T]) -> T:
        line = ",".join([letter, *(str(int(a)) for a in args)]) + "\r"
        with self._lock:
            return self._tries(letter, line, parse)

    def _tries(self, letter: str, line: str, parse: Callable[[list[str]], T]) -> T:
        import serial

        last = "no answer"
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats.retries += 1
            self.stats.commands += 1
            try:
                if self._owed:
                    # a reply that missed its timeout may still be on its way: take it off the
                    # line first, or it would pass for the answer to this command (the answers
                    # carry no sequence number; a late "d" would confirm a stop never answered)
                    self._serial.read_until(b"\n")
                    self._owed = 0
                self._serial.reset_input_buffer()
                self._serial.write(line.encode("ascii"))
                raw = self._serial.read_until(b"\n")
            except (serial.SerialException, OSError, termios.error) as exc:   # a port that is gone
                raise RobotIOError(f"the link failed ({exc})", self.robot, self.port) from None
            if not raw.endswith(b"\n"):
                self.stats.timeouts += 1
                self._owed = 1
                last = "no answer within the timeout"
                continue
            try:
                parts = raw.decode("ascii").strip().split(",")
                if parts[0] != letter.lower():
                    raise ValueError(f"expected the echo {letter.lower()!r}")
                return parse(parts[1:])
            except (ValueError, UnicodeDecodeError) as exc:
                self.stats.garbled += 1
                last = f"garbled answer {raw!r} ({exc})"
                continue
        raise RobotIOError(f"{letter} failed after {self.retries + 1} tries: {last}", self.robot, self.port)

    # -- commands ------------------------------------------------------------------------------
    def set_speed(self, left: int, right: int) -> None:
        """``D,l,r``: wheel speeds in units of 8 mm/s (integers within ±127)."""
        for name, u in (("left", left), ("right", right)):
            if not -MAX_UNITS <= int(u) <= MAX_UNITS:
                raise RobotIOError(f"{name} speed {u} outside ±{MAX_UNITS} units", self.robot, self.port)
        self.transact("D", (left, right))

    def stop(self) -> None:
        self.set_speed(0, 0)

    def read_speed(self) -> tuple[int, int]:
        """``E``: the wheel speeds, units of 8 mm/s."""
        left, right = self.transact("E", fields=2, bounds=(-MAX_UNITS, MAX_UNITS))
        return left, right

    def set_position(self, left: int, right: int) -> None:
        """``G,l,r``: set the 32-bit position counters (pulses of 0.08 mm)."""
        self.transact("G", (left, right))

    def read_position(self) -> tuple[int, int]:
        """``H``: the position counters, pulses of 0.08 mm."""
        left, right = self.transact("H", fields=2)
        return left, right

    def proximity(self) -> list[int]:
        """``N``: the 8 infra-red proximity sensors, 10-bit values."""
        return self.transact("N", fields=8, bounds=(0, 1023))

    def version(self) -> tuple[str, str]:
        """``B``: BIOS version and protocol revision as the firmware writes them (K-Team's manual:
        ``b,5.02,5.01``)."""
        version, revision = self.transact_text("B", fields=2)
        return version, revision

    def led(self, number: int, state: int) -> None:
        """``L,n,s``: LED ``number`` (0 or 1) off (0), on (1) or toggled (2)."""
        if number not in (0, 1) or state not in (0, 1, 2):
            raise RobotIOError(f"LED {number}, state {state}: expected LED 0/1 and state 0/1/2",
                               self.robot, self.port)
        self.transact("L", (number, state))

    def close(self) -> None:
        self._serial.close()


def _integers(parts: list[str], fields: int | None, bounds: tuple[int, int]) -> list[int]:
    values = [int(p) for p in parts]
    if fields is not None and len(values) != fields:
        raise ValueError(f"expected {fields} values, got {len(values)}")
    if any(not bounds[0] <= v <= bounds[1] for v in values):
        raise ValueError(f"a value outside [{bounds[0]}, {bounds[1]}]")
    return values
