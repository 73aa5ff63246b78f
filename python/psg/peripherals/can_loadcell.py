"""The load cell in the ATI Net F/T CAN layout, read through python-can.

Any python-can bus works (a real CAN adapter behind a gateway, or the
emulator's socketcand server with ``interface="socketcand"``); the frames are
decoded in Rust (:class:`psg._psg_io.NetFtCanDecoder`). One :meth:`read`
sends the 1-byte short request on the base ID and waits for the two answer
frames (base+5, base+6).

Where the box is, as psg-collect's ``--loadcell`` spells it
(:meth:`CanLoadCellConfig.from_url`)::

    can:INTERFACE:CHANNEL[@HOST[:PORT]][?base_id=ID&cpf=N&cpt=N&timeout=S&rate=HZ]

    can:socketcand:can0@127.0.0.1:29536   python-can's socketcand client (host and port needed)
    can:socketcand:can0                   the same, at a default endpoint (the emulator's)
    can:socketcan:can0                    a Linux SocketCAN interface (no host)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from urllib.parse import parse_qsl

import can

from psg._psg_io import DeviceTimeout, NetFtCanDecoder, ProtocolError


@dataclass(frozen=True)
class CanLoadCellConfig:
    """Where the box is and how its 16-bit values scale."""

    host: str = "127.0.0.1"  # socketcand server (the emulator binds 127.0.0.1 only)
    port: int = 29536  # socketcand's TCP port
    channel: str = "can0"  # bus name served by socketcand (or the interface's channel)
    base_id: int = 0x100  # the box's base CAN ID (DIP switches)
    counts_per_force: float = 32.0  # counts per N of the CAN values
    counts_per_torque: float = 1000.0  # counts per N·m of the CAN values
    timeout_s: float = 1.0  # longest wait for one answer
    interface: str = "socketcand"  # python-can interface; host/port only apply to socketcand
    request_rate_hz: float | None = None  # requests per second of a CanLoadCellFeeder; None = its default

    @classmethod
    def from_url(
        cls, url: str, *, endpoint: str | None = None, channel: str | None = None, base_id: int | None = None
    ) -> CanLoadCellConfig:
        """Parse ``can:INTERFACE:CHANNEL[@HOST[:PORT]][?key=value&...]`` (keys ``base_id``,
        ``cpf``, ``cpt``, ``timeout``, ``rate``). ``endpoint`` (``HOST:PORT``), ``channel``
        and ``base_id`` fill what the URL leaves out (psg-collect passes the emulator's).
        Raises ValueError naming the URL and what is wrong."""

        def bad(why: str) -> ValueError:
            return ValueError(
                f"bad CAN load-cell URL {url!r}: {why} "
                "(expected can:INTERFACE:CHANNEL[@HOST[:PORT]][?base_id=ID&cpf=N&cpt=N&timeout=S&rate=HZ])"
            )

        if not url.startswith("can:"):
            raise bad("it must start with 'can:'")
        rest, _, query = url[len("can:") :].partition("?")
        rest, at, where = rest.partition("@")
        interface, _, chan = rest.partition(":")
        if not interface or ":" in chan:
            raise bad("INTERFACE and CHANNEL are separated by one ':'")
        chan = chan or channel or ""
        if not chan:
            raise bad("no CHANNEL (e.g. can0)")
        kw: dict = {"interface": interface, "channel": chan, "timeout_s": 0.25}
        if interface == "socketcand":
            where = where if at else (endpoint or "")
            if not where:
                raise bad("socketcand needs the server: can:socketcand:CHANNEL@HOST[:PORT]")
            host, colon, port = where.rpartition(":") if ":" in where else (where, "", "")
            if not colon:
                host, port = where, str(cls.port)
            if not host or not port.isdigit() or not 0 < int(port) < 65536:
                raise bad(f"{where!r} is not HOST[:PORT]")
            kw.update(host=host, port=int(port))
        elif at:
            raise bad(f"@HOST applies to socketcand only, not to the {interface!r} interface")
        if base_id is not None:
            kw["base_id"] = base_id
        keys = {
            "base_id": ("base_id", lambda v: int(v, 0)),
            "cpf": ("counts_per_force", float),
            "cpt": ("counts_per_torque", float),
            "timeout": ("timeout_s", float),
            "rate": ("request_rate_hz", float),
        }
        for key, value in parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query)) if query else []:
            if key not in keys:
                raise bad(f"unknown parameter {key!r} (known: {', '.join(keys)})")
            field, conv = keys[key]
            try:
                kw[field] = conv(value)
            except ValueError:
                raise bad(f"{key}={value!r} is not a number") from None
            if key != "base_id" and not kw[field] > 0:
                raise bad(f"{key}={value!r} must be positive")
        if not 0 <= kw.get("base_id", cls.base_id) <= 0x7FF - 6:
            raise bad(f"base_id {kw['base_id']:#x}: base+6 must be a standard 11-bit id")
        return replace(cls(), **kw)


@dataclass(frozen=True)
class LoadCellSample:
    """One decoded short sample."""

    wrench: tuple[float, float, float, float, float, float]  # Fx, Fy, Fz (N), Tx, Ty, Tz (N·m)
    status: int  # the box's status word; non-zero = error or range exceeded
    overload: bool  # the sensing range is exceeded (the bridge's status rule)
    status_error: bool  # a status bit other than the range bit is set: a sensor fault (same rule)
    sample: int  # the box's 16-bit sample counter
    timestamp: float  # python-can's timestamp of the second frame (the emulator's plant time)


@dataclass
class CanLoadCellStats:
    """What went wrong so far, as counts."""

    samples: int = 0  # samples decoded
    malformed: int = 0  # answer frames rejected by the decoder
    gaps: int = 0  # samples missing per the box's counter (never arrived; not duplicates or late ones)
    duplicates: int = 0  # answers whose sample# had already arrived (not returned)
    reordered: int = 0  # answers older than one already returned (not returned)
    timeouts: int = 0  # reads that got no complete answer in time
    foreign_frames: int = 0  # frames for other IDs (ignored)
    late_frames: int = 0  # frames that arrived after their read timed out (discarded by drain)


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
        if bus is None:
            c = self.config
            where = {"host": c.host, "port": c.port} if c.interface == "socketcand" else {}
            bus = can.Bus(interface=c.interface, channel=c.channel, **where)
        self.bus = bus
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
            self.stats.duplicates, self.stats.reordered = self._decoder.duplicates, self._decoder.reordered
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
                status_error=got["status_error"],
                sample=got["sample"],
                timestamp=msg.timestamp,
            )
        self.stats.timeouts += 1
        raise DeviceTimeout(f"no Net F/T CAN answer from base id {self.config.base_id:#x} within {timeout} s")

    def drain(self) -> int:
        """Discard frames already received (answers to a request that timed out: reading
        them later would pass an old sample off as new); returns how many."""
        n = 0
        while self.bus.recv(timeout=0) is not None:
            n += 1
        self.stats.late_frames += n
        return n

    def close(self) -> None:
        """Shut the bus down if this reader opened it."""
        if self._own_bus:
            self.bus.shutdown()

    def __enter__(self) -> CanLoadCell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
