"""Type stubs for the native module ``psg._psg_io`` (Rust, PyO3).

Each area keeps its own section headed ``# --- <area> ---``; edit only yours.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, Literal, NotRequired, TypedDict, final

import numpy as np
import numpy.typing as npt

from psg import PsgError as PsgError  # the root of every psg error, Python's too

__version__: str

# --- dtw ---
# Banded DTW with the augmentation reference's rules: symmetric step pattern
# (dtw-python ``symmetric1``), Euclidean local cost over channels, Sakoe-Chiba band
# ``|i - j| <= window`` with ``window=None`` meaning ceil(max(P, S) / 10), ties in the
# traceback resolved diagonal > up (prototype step) > left (sample step).
# Inputs are converted to float64; NaN/inf, empty series, mismatched channels and a
# band narrower than the length difference raise ValueError.

def dtw(
    prototype: npt.ArrayLike,  # (P,) or (P, C)
    sample: npt.ArrayLike,  # (S,) or (S, C)
    *,
    window: int | None = None,
    return_path: bool = False,
) -> float | tuple[float, npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Distance, or ``(distance, prototype_idx, sample_idx)`` with ``return_path=True``."""

def dtw_batch(
    prototypes: npt.ArrayLike,  # (N, P, C)
    samples: npt.ArrayLike,  # (N, S, C)
    *,
    window: int | None = None,
    return_path: bool = False,
) -> (
    npt.NDArray[np.float64]
    | tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]
):
    """Distances ``(N,)``, or ``(distances, prototype_idx, sample_idx, offsets)``: pair k's
    path is ``prototype_idx[offsets[k]:offsets[k+1]]`` / ``sample_idx[...]``. Runs without the GIL."""

# --- end dtw ---

# --- rnn ---
# The loop over time of one GRU layer (nn.GRU's equations, gates r, z, n) or one LSTM layer (nn.LSTM's,
# gates i, f, g, o), for psg.models.fused_rnn's autograd functions. Every array is time-major. Arrays must be C-contiguous float32
# (else ValueError; another dtype: TypeError). Every call runs without the GIL.

@final
class GruTrace:
    """Opaque: the gates and states of every step that gru_forward keeps for gru_backward."""

def gru_forward(
    gi: npt.NDArray[np.float32],  # (T, B, 3H): W_ih x + b_ih of every step
    w_hh: npt.NDArray[np.float32],  # (3H, H)
    b_hh: npt.NDArray[np.float32],  # (3H,)
) -> tuple[npt.NDArray[np.float32], GruTrace]:
    """The layer's output ``(T, B, H)`` from h_0 = 0, and its trace."""

def gru_backward(
    w_hh: npt.NDArray[np.float32],  # (3H, H), the forward's
    b_hh: npt.NDArray[np.float32],  # (3H,), the forward's
    trace: GruTrace,
    dout: npt.NDArray[np.float32],  # (T, B, H): dL/d(output)
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """``(dgi, dgh)``, each ``(T, B, 3H)``: dL/d(W_ih x + b_ih) and dL/d(W_hh h_prev + b_hh)."""

@final
class LstmTrace:
    """Opaque: the gates and states of every step that lstm_forward keeps for lstm_backward."""

def lstm_forward(
    gi: npt.NDArray[np.float32],  # (T, B, 4H): W_ih x + b_ih of every step
    w_hh: npt.NDArray[np.float32],  # (4H, H)
    b_hh: npt.NDArray[np.float32],  # (4H,)
) -> tuple[npt.NDArray[np.float32], LstmTrace]:
    """The layer's output ``(T, B, H)`` from h_0 = c_0 = 0, and its trace."""

def lstm_backward(
    w_hh: npt.NDArray[np.float32],  # (4H, H), the forward's
    b_hh: npt.NDArray[np.float32],  # (4H,), the forward's
    trace: LstmTrace,
    dout: npt.NDArray[np.float32],  # (T, B, H): dL/d(output)
) -> npt.NDArray[np.float32]:
    """``(T, B, 4H)``: dL/d(gate pre-activations), the same for the input and the recurrent side."""

# --- end rnn ---

# --- attention ---
# Multi-head self-attention softmax(Q K^T / sqrt(d)) V of every head, for psg.models.fused_attention's
# autograd function. Arrays must be C-contiguous float32 (else ValueError; another dtype: TypeError).
# Every call runs without the GIL.

@final
class AttentionTrace:
    """Opaque: every head's attention weights, kept by attention_forward for attention_backward."""

def attention_forward(
    qkv: npt.NDArray[np.float32],  # (B, T, 3D): [Q | K | V] on the last axis, head h at h*d..(h+1)*d of each
    heads: int,  # D = heads * d
    causal: bool = False,  # step t attends to steps <= t only
) -> tuple[npt.NDArray[np.float32], AttentionTrace]:
    """The output ``(B, T, D)``, heads side by side, and the trace."""

def attention_backward(
    trace: AttentionTrace,
    qkv: npt.NDArray[np.float32],  # (B, T, 3D), the forward's
    dy: npt.NDArray[np.float32],  # (B, T, D): dL/d(output)
) -> npt.NDArray[np.float32]:
    """``(B, T, 3D)``: dL/d(qkv)."""

# --- end attention ---

# --- errors ---
# Raised by every part of the native module. PsgError is psg.PsgError, the root of
# every psg exception (the Python layers' too). DeviceTimeout is also a TimeoutError,
# DeviceDisconnected a ConnectionError, ConfigError and SafetyError ValueErrors.

class ProtocolError(PsgError):
    """A frame or reply that violates protocol v1 (bad CRC, malformed, NACK)."""

class DeviceDisconnected(PsgError, ConnectionError):
    """The device went away (EOF, unplugged); reconnecting is possible."""

class DeviceTimeout(PsgError, TimeoutError):
    """The device did not answer in time."""

class PressureNotSettled(DeviceTimeout):
    """The vented pressure was not still within the timeout: no atmospheric reference was
    taken (``Sampler.start()``; docs/protocol.md 4.1)."""

class ConfigError(PsgError, ValueError):
    """A configuration or calibration value is invalid (the message names the field)."""

class SafetyError(PsgError, ValueError):
    """A command was refused before sending because it is unsafe or invalid."""

# --- end errors ---

# --- rules ---
# Rules both sides need, defined once in Rust (psg_io) and read by Python, never copied.

ROW_FLAGS: dict[str, int]
"""The sampler's row-flag masks by name (STALE, MISSING, SATURATED, VENTED, FAULT, WATCHDOG,
PARTIAL, DISCONNECTED, AFTER_OVERRUN); STALE_SOURCE_BASE is a bit index: source i (in
``Sampler.sources`` order) is stale or missing when bit ``STALE_SOURCE_BASE + min(i, 15)`` is set."""

LOADCELL_CHANNELS: list[str]
"""The load cell's channels, sampler columns ``loadcell.<channel>``: fx_n fy_n fz_n tx_nm ty_nm tz_nm."""

MODEM_MANAGER_HINT: str
"""What to do when a USB CDC port is busy right after plugging in (ModemManager probing it)."""

def feature_names(robot: str) -> list[str]:
    """The dataset features a recording of ``robot`` ("psg", "psf") has, in column order.
    ConfigError for an unknown robot."""

def feature_columns(robot: str) -> dict[str, str]:
    """Feature name -> the sampler column it is recorded from (``pressure_1`` ->
    ``psoc.pressure0_kpa``). ConfigError for an unknown robot."""

def duty_columns(n_channels: int) -> list[str]:
    """The sampler columns of the duties last commanded to each channel (``psoc.cmd_duty0`` ...).
    ConfigError outside 1..6."""

# --- end rules ---

# --- protocol ---
# Protocol v1 (docs/protocol.md). A frame crosses into Python as a dict: "type" (the
# protocol name, e.g. "SET_DUTY"), "seq", "t_us" and the message fields:
#   START: rate_hz · SET_DUTY: duty (list of 1-6 u16) · INFO: fw_version (3-tuple),
#   protocol_version, adc_bits, pwm_bits, n_channels, adc_vref_mv, supply_divider_milli,
#   pwm_high_mv, max_rate_hz, watchdog_ms, overpressure_counts, serial ·
#   SAMPLE: n_channels, flags, supply, pressure, flex, monitor, duty (lists of n_channels) ·
#   ACK: acked_seq, acked_type · NACK: nacked_seq, nacked_type, error (+ error_name) ·
#   FAULT: code (+ code_name), channel (255 = all), detail.

PROTOCOL_VERSION: int  # 1
MAX_CHANNELS: int  # 6
MAX_WIRE: int  # 64: the longest frame on the wire, delimiter included

def encode_frame(seq: int, t_us: int, msg_type: int, payload: bytes, *, version: int = 1) -> bytes:
    """Wire bytes (COBS + 0x00) from raw parts; the payload is not checked against the
    type, so invalid frames can be built on purpose. ProtocolError if payload > 52 bytes."""

def encode_message(frame: dict[str, Any]) -> bytes:
    """Wire bytes of a message dict (the form ``StreamDecoder.feed`` returns).
    ProtocolError names a missing or invalid field."""

def encode_set_duty(seq: int, t_us: int, duty: list[int]) -> bytes:
    """Wire bytes of SET_DUTY with 1-6 raw 16-bit duties (0 = 0 %, 65535 = 100 %)."""

def decode_frame(wire: bytes) -> dict[str, Any]:
    """Decodes one wire frame (trailing 0x00 optional). ProtocolError on any defect."""

def crc16(data: bytes) -> int:
    """CRC-16/IBM-3740 (poly 0x1021, init 0xFFFF, no reflection, xorout 0)."""

class DecoderStats(TypedDict):
    frames: int  # valid frames completed
    bytes: int  # bytes fed
    crc_errors: int  # frames rejected by their CRC
    malformed: int  # frames rejected otherwise (COBS, length, type, field)
    seq_gaps: int  # gaps in the device's seq numbers
    dropped_frames: int  # frames known lost (seq gaps, counted in frames)
    duplicates: int  # frames that arrived twice (not counted as lost)
    reordered: int  # frames that arrived late, after a newer one (not counted as lost)

@final
class StreamDecoder:
    """Chunk-fed decoder: bytes may be split anywhere, garbage is skipped up to the next
    0x00 and counted. Never raises on bad input."""

    def __new__(cls) -> StreamDecoder: ...
    def feed(self, data: bytes) -> list[dict[str, Any]]:
        """Feeds bytes; returns the frames they complete."""
    def decode_samples(self, data: bytes) -> dict[str, Any]:
        """Fast path (GIL released): completed SAMPLE frames as numpy arrays ``seq`` (n,) u16,
        ``t_us`` (n,) u32, ``flags`` (n,) u8, ``supply`` (n,) u16, ``pressure``/``flex``/
        ``monitor``/``duty`` (n, channels) u16; ``other_frames``: non-SAMPLE frames skipped."""
    def count_frames(self, data: bytes) -> int:
        """Feeds bytes and returns only the number of valid frames completed."""
    @property
    def stats(self) -> DecoderStats: ...
    @property
    def pending_len(self) -> int:
        """Bytes held of a frame whose delimiter has not arrived."""
    def reset_seq(self) -> None:
        """Forget the last seq (after a reconnect) so the next frame is not a gap."""

# --- end protocol ---

# --- sensors ---

@final
class Calibration:
    """A board calibration: per-channel MPXH6400A, flex sensor and ITV1030 units,
    the gauge reference and the safety limit. See crates/psg_io/calibration/default.toml."""

    @staticmethod
    def default_gripper(n_channels: int = 3) -> Calibration:
        """Datasheet-nominal values for 1-6 channels."""
    @staticmethod
    def from_path(path: str | os.PathLike[str]) -> Calibration:
        """Loads ``.json`` as JSON, anything else as TOML. ConfigError names the field."""
    @staticmethod
    def from_toml(text: str) -> Calibration: ...
    @staticmethod
    def from_json(text: str) -> Calibration: ...
    def hash(self) -> str:
        """SHA-256 hex of the canonical JSON (recorded in the dataset)."""
    def to_toml(self) -> str: ...
    def to_json(self) -> str:
        """Canonical JSON: every field, defaults filled in."""
    @property
    def n_channels(self) -> int: ...
    @property
    def max_pressure_kpa(self) -> float:
        """Safety limit, kPa gauge (default 290)."""
    @property
    def atmospheric_kpa(self) -> float | None:
        """Configured gauge reference, kPa absolute; None = capture vented at start."""
    @property
    def board(self) -> str: ...
    def max_safe_duty(self, channel: int, pwm_high_v: float) -> float:
        """Highest duty (0..1) whose regulator set point is max_pressure_kpa."""
    def capture_atmospheric(
        self,
        info: dict[str, Any],
        supply: npt.NDArray[np.uint16],  # (n,)
        pressure: npt.NDArray[np.uint16],  # (n, k)
        duty: npt.NDArray[np.uint16],  # (n, k), must be all 0 (vented)
    ) -> npt.NDArray[np.float64]:
        """Gauge reference per channel (k,), kPa absolute. ConfigError if not vented."""
    def convert(
        self,
        info: dict[str, Any],
        supply: npt.NDArray[np.uint16],  # (n,)
        pressure: npt.NDArray[np.uint16],  # (n, k)
        flex: npt.NDArray[np.uint16],  # (n, k)
        monitor: npt.NDArray[np.uint16],  # (n, k)
        duty: npt.NDArray[np.uint16],  # (n, k)
        *,
        atmospheric_kpa: list[float] | None = None,  # one value or k; default: the file's or 101.325
    ) -> dict[str, npt.NDArray[Any]]:
        """Raw counts → units: supply_v (n,); pressure_kpa (gauge), pressure_abs_kpa, flex_v,
        flex_ohm, bend_deg, monitor_kpa, duty (0..1), set_kpa (n, k) float64;
        pressure_saturated (n, k) bool (flagged, never clipped)."""

# --- end sensors ---

# --- sampler ---
# A Rust thread ticks at a fixed rate on absolute CLOCK_MONOTONIC deadlines, polls
# every source, fuses their latest values into one row and sends the device its
# heartbeat and the latest duties. A missed tick is skipped and counted (never
# bunched); the row's ``tick`` shows the hole. Row ``flags`` bits: 0 stale,
# 1 missing, 2 saturated, 3 vented, 4 fault, 5 watchdog, 6 partial (some NaN),
# 7 disconnected, 8 after overrun; bit 16+i: source i stale or missing.

class SamplerBatch(TypedDict):
    tick: npt.NDArray[np.uint64]  # (n,) tick index
    host_time_s: npt.NDArray[np.float64]  # (n,) host monotonic time at the tick's wake-up
    device_time_us: npt.NDArray[np.float64]  # (n,) PSoC timestamp of its latest sample, NaN if none
    values: npt.NDArray[np.float64]  # (n, len(columns)); NaN = missing
    ages_ms: npt.NDArray[np.float64]  # (n, len(sources)) age of each source's value, NaN if none
    flags: npt.NDArray[np.uint32]  # (n,) quality bits, see above

class SourceStats(TypedDict):
    packets: int  # packets/frames accepted (pushes, for an ExternalFeed)
    malformed: int  # rejected as malformed or truncated
    gaps: int  # known lost (sequence gaps), counted in packets
    duplicates: int  # packets that arrived twice
    reordered: int  # packets that arrived after a newer one
    tares: NotRequired[int]  # bias (tare) commands sent to this source (not for an ExternalFeed)
    crc_errors: int  # rejected by their checksum
    disconnects: int  # times the link was lost

class FaultCounts(TypedDict, total=False):  # empty without a device
    watchdog: int
    overpressure: int
    adc: int
    supply: int

class AtmosphericReference(TypedDict):
    atmospheric_kpa: list[float]  # kPa absolute, one per channel
    settle_s: float  # host s from the start of the wait (VENT, or the reconnect) until still
    samples: int  # vented samples averaged (the still window's newer half)
    host_time_s: float  # when it was taken
    index: int  # 1 at start, +1 per reconnect

class SamplerEvent(TypedDict):
    kind: Literal[
        "fault", "nack", "disconnected", "reconnected", "reference_taken", "reference_not_settled", "board_changed"
    ]
    host_time_s: float
    code: NotRequired[str]  # fault and nack: the code's name
    channel: NotRequired[int]  # fault: 255 = all channels
    detail: NotRequired[int | str]  # fault: its detail word; board_changed: the INFO fields that differ
    msg_type: NotRequired[int]  # nack: the refused message's type byte
    atmosphere: NotRequired[AtmosphericReference]  # reference_taken
    last_change_kpa: NotRequired[float]  # reference_not_settled: the last half-to-half change

class SamplerStats(TypedDict):
    ticks: int  # ticks executed (rows produced, buffered or dropped)
    overruns: int  # ticks skipped because their deadline had passed
    dropped_rows: int  # rows dropped because the buffer was full
    p50_ms: float  # lateness (wake - deadline) percentiles and maximum, ms; NaN before a tick
    p99_ms: float
    max_ms: float
    drift_ms: float  # lateness of the latest tick
    last_tick: int
    period_ms: float
    timer_slack_reduced: bool
    realtime: bool  # runs under SCHED_FIFO
    running: bool
    vent_latched: Literal["requested", "watchdog", "overpressure", "reconnected"] | None
    controller_active: bool  # a duty schedule still commands
    device_vents: int  # vents the board did by itself; set_duty lifts one only after stats() reported it
    atmosphere: AtmosphericReference | None  # the reference in use (re-taken after a reconnect); None: configured
    crc_errors: int  # summed over the sources
    malformed: int
    seq_gaps: int
    sources: dict[str, SourceStats]  # by source name, device first
    faults: FaultCounts
    events: list[SamplerEvent]  # last device events, oldest first
    errors: list[str]  # last source/command errors, oldest first
    # the device session's counters, only with a device attached:
    acks: NotRequired[int]
    nacks: NotRequired[int]
    unacked: NotRequired[int]  # commands unacknowledged 1 s after they were sent
    clamped: NotRequired[int]  # duties lowered to the safe maximum
    frames_sent: NotRequired[int]
    disconnects: NotRequired[int]
    reconnects: NotRequired[int]
    references_taken: NotRequired[int]  # atmospheric references taken: 1 at start, +1 per reconnect
    reference_timeouts: NotRequired[int]  # waits for still vented pressure that timed out
    board_changes: NotRequired[int]  # reconnects after which INFO differed (duties then refused)

@final
class Sampler:
    """Fixed-rate sampler over the PSoC (a tty path such as ``/dev/ttyACM0`` or
    ``socket://host:port``) and optional load-cell / mocap URLs (``rdt://``, ``natnet://``).
    Construction opens the port and reads INFO (DeviceDisconnected naming the path if
    there is no device, DeviceTimeout if it does not answer); ``start()`` vents, starts
    the stream, waits for the vented pressure to be still and captures the atmosphere
    from it (PressureNotSettled if it is not within 10 s; docs/protocol.md 4.1), and
    starts the thread. As a context manager it
    starts on entry and stops (venting) on exit."""

    def __new__(
        cls,
        port: str,
        *,
        rate_hz: float = 10.0,  # 1..1000
        calibration: str | None = None,  # TOML/JSON calibration file; None = nominal parts
        max_pressure_kpa: float = 290.0,  # duties are clamped to this set point (kPa gauge)
        loadcell: str | ExternalFeed | None = None,  # rdt://HOST[:PORT], or a feed pushed from Python (CAN)
        mocap: str | ExternalFeed | None = None,  # natnet://HOST[:PORT], or a feed
        buffer_rows: int = 100_000,  # rows kept for read(); beyond, new rows are dropped and counted
        heartbeat: bool = True,
        realtime_priority: int
        | None = None,  # opt-in SCHED_FIFO 1-99 for the sampler thread; refused quietly without privilege
    ) -> Sampler: ...
    @staticmethod
    def synthetic(
        *, rate_hz: float = 10.0, channels: int = 8, buffer_rows: int = 100_000, realtime_priority: int | None = None
    ) -> Sampler:
        """A sampler on an in-memory sine source, no device (benchmarks, self-checks)."""
    def start(self) -> None: ...
    def set_duty(self, duties: Sequence[float]) -> None:
        """Queue one duty (0..1) per channel for the next tick. NaN, negative, > 1 or a
        wrong count raise SafetyError and nothing is sent; above the limit is clamped.
        It lifts a vent latch, but one the board did by itself (watchdog, overpressure,
        reconnect) only once ``stats()`` has reported it: duties sent before are void
        (``stats()["errors"]``), so check-then-command never re-pressurises such a board."""
    def vent(self) -> None:
        """Vent every channel at the next tick and hold it: a duty schedule on the sampler
        thread (``virtual_sampler``) is turned off for good, and only ``set_duty`` commands
        duties again. A device FAULT that vented the board (watchdog, overpressure) or a
        reconnect latches the same way (``stats()["vent_latched"]``)."""
    def tare(self) -> None:
        """Tare (bias) the load cell at the next tick; counted in ``stats()["sources"][name]["tares"]``."""
    def read(self, timeout: float | None = None) -> SamplerBatch:
        """All rows since the last read (arrays handed over without a copy), waiting up to
        ``timeout`` s for one (None: until one arrives or the sampler stops); the GIL is
        released while waiting. Empty arrays on timeout."""
    def stats(self) -> SamplerStats: ...
    def stop(self) -> None:
        """Stop and join the thread; the device is vented and stopped. Rows stay readable."""
    @property
    def running(self) -> bool: ...
    @property
    def columns(self) -> list[str]: ...
    @property
    def sources(self) -> list[str]: ...
    @property
    def info(self) -> dict[str, Any] | None: ...
    def __enter__(self) -> Sampler: ...
    def __exit__(self, *args: object) -> bool: ...

@final
class ExternalFeed:
    """A sampler source whose readings are pushed from Python (any thread), e.g. the Net
    F/T CAN load cell read through python-can (``psg.peripherals.CanLoadCellFeeder``).
    Pass it as ``Sampler(port, loadcell=feed)``; every sampler given it reads the newest
    push. Pushes are stamped on CLOCK_MONOTONIC as they arrive, so the sampler's age is
    the reading's own: a reader that stops pushing shows as a growing age and the value
    is flagged stale. Dropping or closing the feed reads as a disconnected source."""

    def __new__(cls, name: str, channels: Sequence[str]) -> ExternalFeed:
        """``name`` is the column prefix (``loadcell``); ConfigError on a bad or repeated name."""
    def push(self, values: Sequence[float], *, saturated: bool = False, fault: bool = False) -> None:
        """One value per channel (NaN = missing). ConfigError (nothing stored) on a wrong
        count or an infinite value; DeviceDisconnected after ``close()``."""
    def count(
        self, *, malformed: int = 0, gaps: int = 0, crc_errors: int = 0, duplicates: int = 0, reordered: int = 0
    ) -> None:
        """Add to the reader's error counters (shown in the sampler's per-source stats)."""
    def disconnected(self) -> None:
        """The reader lost its link: rows are flagged disconnected until the next push."""
    def close(self) -> None:
        """No more pushes; the sampler sees the source disconnected from now on."""
    def stats(self) -> SourceStats: ...
    @property
    def name(self) -> str: ...
    @property
    def channels(self) -> list[str]: ...

# --- end sampler ---

# --- sim ---
# The emulated rig (firmware_sim): the PSoC firmware over an emulated HAL on a
# physical model of the gripper, serving its real protocols on 127.0.0.1.

class EmulatorLinkStats(TypedDict):
    disconnects: int  # times the PSoC link was unplugged
    overflowed_bytes: int  # bytes lost because the host did not read
    bytes_sent: int  # bytes the board sent
    corrupted: int  # injected faults: frames corrupted, dropped, stalls
    dropped: int
    stalled: int

@final
class Emulator:
    """The rig in real time. ``config`` is a TOML file (``default_config_toml()``
    documents every key); ``robot`` "psg" (3 fingers) or "psf" (1 finger);
    ``behaviour`` "free" or "tip"; ``faults`` overrides keys of the ``[faults]``
    table (corrupt_rate, drop_rate, stall_at_s, stall_s, disconnect_at_s,
    reconnect_after_s, saturate_at_s, saturate_s, saturate_channel,
    saturate_sensor; times count from the first START). Bad keys or values raise
    ConfigError naming the key. Ports are free ones unless ``standard_ports``."""

    def __new__(
        cls,
        config: str | os.PathLike[str] | None = None,
        *,
        seed: int = 0,
        robot: str = "psg",
        behaviour: str = "free",
        faults: dict[str, Any] | None = None,
        tcp_port: int | None = None,  # also serve the PSoC link on 127.0.0.1:PORT (0 = free)
        symlink: str | os.PathLike[str] | None = None,  # stable path to the current pty
        standard_ports: bool = False,
    ) -> Emulator: ...
    def start(self) -> None: ...
    def endpoints(self) -> dict[str, Any]:
        """psoc (pty path), psoc_link, psoc_tcp, rdt, socketcand, can_bus, can_base_id,
        natnet (``127.0.0.1:PORT`` strings), robot, n_channels."""
    def link_stats(self) -> EmulatorLinkStats: ...
    def set_behaviour(self, behaviour: str) -> None:
        """Place ("tip") or remove ("free") the contact bulb."""
    def stop(self) -> None: ...
    def __enter__(self) -> Emulator: ...
    def __exit__(self, *args: object) -> bool: ...

@final
class PlantState:
    """The plant's state that carries from one episode to the next of a run: each finger's
    accumulated contact wear (docs/emulator.md). Pass the same object to every episode's
    ``virtual_sampler``; ``reset()`` gives fresh fingers."""

    def __new__(cls) -> PlantState: ...
    @property
    def exposure_s(self) -> list[float]:
        """Per finger, the contact exposure accrued so far, s at the reference load."""
    def reset(self) -> None:
        """Forget the wear: the next episode starts with fresh fingers."""

def virtual_sampler(
    duties: npt.NDArray[np.float64],  # (m, n_channels): row i in effect from tick i * hold_ticks
    *,
    config: str | os.PathLike[str] | None = None,
    seed: int = 0,
    robot: str = "psg",
    behaviour: str = "free",
    faults: dict[str, Any] | None = None,  # keys of the config's [faults] table
    rate_hz: float = 10.0,
    hold_ticks: int = 1,
    ticks: int | None = None,  # the sampler stops by itself after this many ticks; default m * hold_ticks
    loadcell: bool = True,  # the emulated ATI sensor over RDT/UDP on 127.0.0.1
    mocap: bool = True,  # the emulated Motive over NatNet/UDP on 127.0.0.1
    max_pressure_kpa: float = 290.0,
    calibration: str | os.PathLike[str] | None = None,
    tare: bool = True,  # bias the load cell before the first tick (its power-up offset removed)
    plant_state: PlantState | None = None,  # wear carried from earlier episodes (and left there); None: fresh fingers
) -> Sampler:
    """A Sampler (not started) on a virtual-time rig, every source through its real
    byte path; the duties are commanded on the sampler thread (tick 0 is read vented).
    ``start()``, then ``read()`` until ``running`` is False (or ``stop()`` early); or
    ``psg.sim.run_virtual`` for every row at once. A bad shape or ``hold_ticks`` raises
    ConfigError, an unsafe row SafetyError naming it."""

def plant_run(
    steps: int,
    *,
    config: str | os.PathLike[str] | None = None,
    seed: int = 0,
    robot: str = "psg",
    behaviour: str = "free",
    duty: float = 0.6,
) -> float:
    """Step the plant alone (benchmark); returns the plant seconds simulated."""

def default_config_toml() -> str:
    """The shipped configuration file, every key with its default and a comment."""

# --- end sim ---

# --- peripherals ---
# The load cell (ATI RDT over UDP, Net F/T CAN) and the mocap (NatNet 4.1
# unicast) codecs, and their emulated servers. Malformed or truncated packets
# raise ProtocolError; bad settings raise ConfigError.

def rdt_request(command: str, sample_count: int = 0) -> bytes:
    """The 8-byte big-endian RDT request; ``command`` is "stop", "realtime",
    "buffered", "bias" or "reset_latch"; ``sample_count`` 0 streams until stopped."""

def rdt_decode(
    packet: bytes, *, counts_per_force: float = 1e6, counts_per_torque: float = 1e6
) -> list[dict[str, object]]:
    """Records of one RDT datagram (a multiple of 36 bytes): ``rdt_sequence``,
    ``ft_sequence``, ``status``, ``overload`` (bit 30), ``counts`` (6 ints) and
    ``wrench`` (Fx, Fy, Fz in N; Tx, Ty, Tz in N·m)."""

@final
class NetFtCanDecoder:
    """Pairs the Net F/T CAN short answer frames (base+5: Fx Tx Fy Ty; base+6:
    Fz Tz status sample#, int16 LE) into samples, counting bad frames and gaps."""

    def __new__(
        cls, base_id: int, *, counts_per_force: float = 32.0, counts_per_torque: float = 1000.0
    ) -> NetFtCanDecoder: ...
    @property
    def base_id(self) -> int: ...
    def request(self) -> tuple[int, bytes]:
        """``(base_id, b"\\x02")``: ask for one short sample."""
    def bias_request(self) -> tuple[int, bytes]:
        """``(base_id, b"\\x04")``: zero at the current load."""
    def feed(self, arbitration_id: int, data: bytes) -> dict[str, object] | None:
        """A sample dict (``counts``, ``wrench``, ``status``, ``overload``,
        ``status_error``, ``sample``) when this frame completes one, else None (``overload``:
        the range bit 0x4000; ``status_error``: any other status bit, the bridge's rule); a bad answer frame
        is counted in ``malformed`` and raises ProtocolError."""
    @property
    def malformed(self) -> int: ...
    @property
    def gaps(self) -> int: ...
    @property
    def duplicates(self) -> int: ...
    @property
    def reordered(self) -> int: ...

def natnet_connect(major: int = 4, minor: int = 1) -> bytes:
    """The SDK's CONNECT datagram ("Ping", requested version)."""

def natnet_request(message_id: int) -> bytes:
    """A header-only request: KEEPALIVE 10, REQUEST_MODELDEF 4, REQUEST_FRAMEOFDATA 6, DISCONNECT 9."""

def natnet_decode(packet: bytes, *, version: tuple[int, int] = (4, 1)) -> dict[str, object]:
    """One server datagram: ``message_id`` plus, for SERVERINFO (``app_name``,
    ``server_version``, ``natnet_version``, ``high_res_clock_hz``, ``multicast``),
    MODELDEF (``marker_sets``: name -> marker names, ``rigid_bodies``) or
    FRAMEOFDATA (``frame_number``, ``timestamp``, ``stamp_camera_mid_exposure``,
    ``marker_sets_mm``, ``labeled_markers_mm`` as ``(model_id, marker_id,
    (x, y, z), occluded)``, ``rigid_bodies``); other ids carry ``payload``."""

class PeripheralStats(TypedDict):
    rdt_records: int
    rdt_datagrams_dropped: int
    rdt_bad_requests: int
    can_samples: int
    can_biases: int
    can_bad_messages: int
    natnet_frames: int
    natnet_frames_dropped: int
    natnet_connects: int

@final
class PeripheralSim:
    """The emulated load cell (RDT/UDP, Net F/T CAN over socketcand/TCP) and
    mocap (NatNet/UDP, 30 markers) on 127.0.0.1, streaming from Rust threads
    whatever ``set_state`` last set. Ports 0 pick free ones (see ``endpoints``)."""

    def __new__(
        cls,
        *,
        rdt_port: int = 0,
        socketcand_port: int = 0,
        natnet_port: int = 0,
        can_base_id: int = 0x100,
        rdt_rate_hz: float = 200.0,
        natnet_rate_hz: float = 120.0,
        counts_per_force: float = 1e6,
        counts_per_torque: float = 1e6,
        loss_rate: float = 0.0,
        seed: int = 0,
    ) -> PeripheralSim: ...
    def set_state(
        self,
        *,
        t_s: float,
        force_n: tuple[float, float, float] = (0.0, 0.0, 0.0),
        torque_nm: tuple[float, float, float] = (0.0, 0.0, 0.0),
        overload: bool = False,
        markers_mm: list[tuple[float, float, float]] | None = None,  # 30 markers, finger-major
        marker_visible: list[bool] | None = None,  # 30 flags; False = occluded
    ) -> None: ...
    @property
    def endpoints(self) -> dict[str, object]:
        """``{"rdt": "127.0.0.1:P", "socketcand": ..., "can_base_id": ID, "natnet": ...}``."""
    def stats(self) -> PeripheralStats: ...
    def stop(self) -> None:
        """Stop the servers and join their threads (idempotent)."""
    def __enter__(self) -> PeripheralSim: ...
    def __exit__(self, *args: object) -> bool: ...

# --- end peripherals ---
