"""The load cell in the ATI Net F/T CAN layout, read through python-can.

Any python-can bus works (a real CAN adapter behind a gateway, or the
emulator's socketcand server with ``interface="socketcand"``); the frames are
decoded in Rust (:class:`psg._psg_io.NetFtCanDecoder`). One :meth:`read`
sends the 1-byte short request on the base ID and waits for the two answer
frames (base+5, base+6).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import can

from psg._psg_io import DeviceTimeout, NetFtCanDecoder, ProtocolError


@dataclass(frozen=True)
class CanLoadCellConfig:
    """Where the box is and how its 16-bit values scale."""

    host: str = "127.0.0.1"  # socketcand server (the emulator binds 127.0.0.1 only)
    port: int = 29536  # socketcand's TCP port
    channel: str = "can0"  # bus name served by socketcand
    base_id: int = 0x100  # the box's base CAN ID (DIP switches)
    counts_per_force: float = 32.0  # counts per N of the CAN values
    counts_per_torque: float = 1000.0  # counts per N·m of the CAN values
    timeout_s: float = 1.0  # longest wait for one answer


@dataclass(frozen=True)
class LoadCellSample:
    """One decoded short sample."""

    wrench: tuple[float, float, float, float, float, float]  # Fx, Fy, Fz (N), Tx, Ty, Tz (N·m)
    status: int  # the box's status word; non-zero = error or range exceeded
    overload: bool  # the sensing range is exceeded
    sample: int  # the box's 16-bit sample counter
    timestamp: float  # python-can's timestamp of the second frame (the emulator's plant time)


@dataclass
class CanLoadCellStats:
    """What went wrong so far, as counts."""

    samples: int = 0  # samples decoded
    malformed: int = 0  # answer frames rejected by the decoder
    gaps: int = 0  # samples skipped per the box's counter
    timeouts: int = 0  # reads that got no complete answer in time
    foreign_frames: int = 0  # frames for other IDs (ignored)


class CanLoadCell:
    """Request/response reader of one Net F/T CAN box.

    >>> with CanLoadCell(CanLoadCellConfig(port=port)) as cell:   # doctest: +SKIP
    ...     cell.bias()
    ...     print(cell.read().wrench)
    """

    def __init__(self, config: CanLoadCellConfig | None = None, *, bus: can.BusABC | None = None) -> None:
        self.config = config or CanLoadCellConfig()
        self._decoder = NetFtCanDecoder(
            self.config.base_id,
            counts_per_force=self.config.counts_per_force,
            counts_per_torque=self.config.counts_per_torque,
        )
        self._own_bus = bus is None
        self.bus = bus or can.Bus(
            interface="socketcand", host=self.config.host, port=self.config.port, channel=self.config.channel
        )
        self.stats = CanLoadCellStats()

    def _send(self, request: tuple[int, bytes]) -> None:
        arbitration_id, data = request
        self.bus.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False))

    def bias(self) -> None:
        """Zero the sensor at its current load (request 0x04)."""
        self._send(self._decoder.bias_request())

    def read(self, timeout_s: float | None = None) -> LoadCellSample:
        """Request one sample and wait for it; raises DeviceTimeout if it does not come."""
        timeout = self.config.timeout_s if timeout_s is None else timeout_s
        self._send(self._decoder.request())
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            msg = self.bus.recv(timeout=left)
            if msg is None:
                break
            try:
                got = self._decoder.feed(msg.arbitration_id, bytes(msg.data))
            except ProtocolError:
                got = None  # counted by the decoder; keep waiting for a good answer
            self.stats.malformed = self._decoder.malformed
            if got is None:
                if msg.arbitration_id - self.config.base_id not in (5, 6):
                    self.stats.foreign_frames += 1
                continue
            self.stats.samples += 1
            self.stats.gaps = self._decoder.gaps
            return LoadCellSample(
                wrench=tuple(got["wrench"]),  # type: ignore[arg-type]
                status=got["status"],
                overload=got["overload"],
                sample=got["sample"],
                timestamp=msg.timestamp,
            )
        self.stats.timeouts += 1
        raise DeviceTimeout(f"no Net F/T CAN answer from base id {self.config.base_id:#x} within {timeout} s")

    def close(self) -> None:
        """Shut the bus down if this reader opened it."""
        if self._own_bus:
            self.bus.shutdown()

    def __enter__(self) -> CanLoadCell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
