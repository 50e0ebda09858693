"""The iRobot Create 2 Open Interface at byte level: pure functions, no I/O.

Facts from *iRobot Create 2 Open Interface (OI) Specification based on the Roomba 600*
(10 Aug 2016), cited as [SPEC] with its page numbers:

* 115200 baud, 8N1, no flow control (p. 4). Every multi-byte value is a 16-bit two's
  complement number, high byte first (p. 13).
* A command is a one-byte opcode and a fixed (or, for Song, Stream and Query List,
  announced) number of data bytes; the robot waits until all data bytes have arrived
  (p. 8). :class:`CommandParser` implements that rule for the emulator.
* A stream frame is ``[19][n][id1][data1...][id2][data2...]...[checksum]`` where ``n``
  counts the bytes between itself and the checksum and the sum of all frame bytes is
  0 mod 256 (p. 22). :class:`StreamFramer` finds frames in a byte stream that may carry
  ASCII text, corrupted or dropped bytes.

Units here are the protocol's own (mm, mm/s, counts, mV, mA, mAh); the driver converts
to SI at its boundary.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from robot.errors import ProtocolError

#: Stream frame header byte ([SPEC] p. 22).
STREAM_HEADER = 19
#: Period of the sensor stream and of the robot's sensor updates, seconds ([SPEC] p. 21).
STREAM_PERIOD = 0.015
#: Default baud rate ([SPEC] p. 4).
DEFAULT_BAUD = 115200
#: Wheel speed limit of Drive and Drive Direct, mm/s ([SPEC] pp. 13-14).
MAX_WHEEL_SPEED_MM_S = 500
#: Turn-radius limit of Drive, mm ([SPEC] p. 13).
MAX_RADIUS_MM = 2000
#: Drive's special radius values ([SPEC] p. 13).
RADIUS_STRAIGHT = -32768  # 0x8000; 0x7FFF (32767) also means straight
RADIUS_STRAIGHT_ALT = 32767
RADIUS_TURN_CW = -1
RADIUS_TURN_CCW = 1

#: Baud codes of the Baud command ([SPEC] p. 9).
BAUD_CODES: dict[int, int] = {
    0: 300,
    1: 600,
    2: 1200,
    3: 2400,
    4: 4800,
    5: 9600,
    6: 14400,
    7: 19200,
    8: 28800,
    9: 38400,
    10: 57600,
    11: 115200,
}


class Opcode(enum.IntEnum):
    """Open Interface opcodes ([SPEC] pp. 8-22)."""

    RESET = 7
    START = 128
    BAUD = 129
    CONTROL = 130
    SAFE = 131
    FULL = 132
    POWER = 133
    SPOT = 134
    CLEAN = 135
    MAX = 136
    DRIVE = 137
    MOTORS = 138
    LEDS = 139
    SONG = 140
    PLAY = 141
    SENSORS = 142
    SEEK_DOCK = 143
    PWM_MOTORS = 144
    DRIVE_DIRECT = 145
    DRIVE_PWM = 146
    STREAM = 148
    QUERY_LIST = 149
    PAUSE_RESUME_STREAM = 150
    SCHEDULING_LEDS = 162
    DIGIT_LEDS_RAW = 163
    DIGIT_LEDS_ASCII = 164
    BUTTONS = 165
    SCHEDULE = 167
    SET_DAY_TIME = 168
    STOP = 173


class OIMode(enum.IntEnum):
    """OI modes as packet 35 reports them ([SPEC] p. 29)."""

    OFF = 0
    PASSIVE = 1
    SAFE = 2
    FULL = 3


#: Fixed number of data bytes after each opcode ([SPEC] pp. 8-22). Song, Stream and
#: Query List announce theirs (see :func:`data_length`).
FIXED_DATA_BYTES: dict[int, int] = {
    Opcode.RESET: 0,
    Opcode.START: 0,
    Opcode.BAUD: 1,
    Opcode.CONTROL: 0,
    Opcode.SAFE: 0,
    Opcode.FULL: 0,
    Opcode.POWER: 0,
    Opcode.SPOT: 0,
    Opcode.CLEAN: 0,
    Opcode.MAX: 0,
    Opcode.DRIVE: 4,
    Opcode.MOTORS: 1,
    Opcode.LEDS: 3,
    Opcode.PLAY: 1,
    Opcode.SENSORS: 1,
    Opcode.SEEK_DOCK: 0,
    Opcode.PWM_MOTORS: 3,
    Opcode.DRIVE_DIRECT: 4,
    Opcode.DRIVE_PWM: 4,
    Opcode.PAUSE_RESUME_STREAM: 1,
    Opcode.SCHEDULING_LEDS: 2,
    Opcode.DIGIT_LEDS_RAW: 4,
    Opcode.DIGIT_LEDS_ASCII: 4,
    Opcode.BUTTONS: 1,
    Opcode.SCHEDULE: 15,
    Opcode.SET_DAY_TIME: 3,
    Opcode.STOP: 0,
}
_VARIABLE = (Opcode.SONG, Opcode.STREAM, Opcode.QUERY_LIST)


# --------------------------------------------------------------------------- packets


@dataclass(frozen=True, slots=True)
class PacketSpec:
    """One single-value sensor packet ([SPEC] pp. 23-36).

    Attributes:
        id: packet ID (7-58).
        name: snake_case name.
        size: data bytes (1 or 2).
        signed: two's complement (True) or unsigned.
        unit: the protocol unit ("mm", "mV", "counts", "" for bits and codes).
    """

    id: int
    name: str
    size: int
    signed: bool = False
    unit: str = ""


_PACKET_LIST: tuple[PacketSpec, ...] = (
    PacketSpec(7, "bumps_wheel_drops", 1),
    PacketSpec(8, "wall", 1),
    PacketSpec(9, "cliff_left", 1),
    PacketSpec(10, "cliff_front_left", 1),
    PacketSpec(11, "cliff_front_right", 1),
    PacketSpec(12, "cliff_right", 1),
    PacketSpec(13, "virtual_wall", 1),
    PacketSpec(14, "wheel_overcurrents", 1),
    PacketSpec(15, "dirt_detect", 1),
    PacketSpec(16, "unused_16", 1),
    PacketSpec(17, "ir_char_omni", 1),
    PacketSpec(18, "buttons", 1),
    PacketSpec(19, "distance", 2, True, "mm"),
    PacketSpec(20, "angle", 2, True, "deg"),
    PacketSpec(21, "charging_state", 1),
    PacketSpec(22, "voltage", 2, False, "mV"),
    PacketSpec(23, "current", 2, True, "mA"),
    PacketSpec(24, "temperature", 1, True, "degC"),
    PacketSpec(25, "battery_charge", 2, False, "mAh"),
    PacketSpec(26, "battery_capacity", 2, False, "mAh"),
    PacketSpec(27, "wall_signal", 2),
    PacketSpec(28, "cliff_left_signal", 2),
    PacketSpec(29, "cliff_front_left_signal", 2),
    PacketSpec(30, "cliff_front_right_signal", 2),
    PacketSpec(31, "cliff_right_signal", 2),
    PacketSpec(32, "unused_32", 1),
    PacketSpec(33, "unused_33", 2),
    PacketSpec(34, "charging_sources", 1),
    PacketSpec(35, "oi_mode", 1),
    PacketSpec(36, "song_number", 1),
    PacketSpec(37, "song_playing", 1),
    PacketSpec(38, "stream_packets", 1),
    PacketSpec(39, "requested_velocity", 2, True, "mm/s"),
    PacketSpec(40, "requested_radius", 2, True, "mm"),
    PacketSpec(41, "requested_right_velocity", 2, True, "mm/s"),
    PacketSpec(42, "requested_left_velocity", 2, True, "mm/s"),
    PacketSpec(43, "left_encoder_counts", 2, True, "counts"),
    PacketSpec(44, "right_encoder_counts", 2, True, "counts"),
    PacketSpec(45, "light_bumper", 1),
    PacketSpec(46, "light_bump_left_signal", 2),
    PacketSpec(47, "light_bump_front_left_signal", 2),
    PacketSpec(48, "light_bump_center_left_signal", 2),
    PacketSpec(49, "light_bump_center_right_signal", 2),
    PacketSpec(50, "light_bump_front_right_signal", 2),
    PacketSpec(51, "light_bump_right_signal", 2),
    PacketSpec(52, "ir_char_left", 1),
    PacketSpec(53, "ir_char_right", 1),
    PacketSpec(54, "left_motor_current", 2, True, "mA"),
    PacketSpec(55, "right_motor_current", 2, True, "mA"),
    PacketSpec(56, "main_brush_motor_current", 2, True, "mA"),
    PacketSpec(57, "side_brush_motor_current", 2, True, "mA"),
    PacketSpec(58, "stasis", 1),
)

#: Single-value packets by ID.
PACKETS: dict[int, PacketSpec] = {p.id: p for p in _PACKET_LIST}
#: Packet IDs by name.
PACKET_IDS: dict[str, int] = {p.name: p.id for p in _PACKET_LIST}

#: Group packets and their members, in the order they are sent ([SPEC] p. 37).
GROUPS: dict[int, tuple[int, ...]] = {
    0: tuple(range(7, 27)),
    1: tuple(range(7, 17)),
    2: tuple(range(17, 21)),
    3: tuple(range(21, 27)),
    4: tuple(range(27, 35)),
    5: tuple(range(35, 43)),
    6: tuple(range(7, 43)),
    100: tuple(range(7, 59)),
    101: tuple(range(43, 59)),
    106: tuple(range(46, 52)),
    107: tuple(range(54, 59)),
}

#: Bits of packet 7 ([SPEC] p. 23).
BUMP_RIGHT = 0x01
BUMP_LEFT = 0x02
WHEEL_DROP_RIGHT = 0x04
WHEEL_DROP_LEFT = 0x08
#: Bits of packet 45, light bumper ([SPEC] p. 31): left, front left, centre left,
#: centre right, front right, right.
LIGHT_BUMPER_BITS: tuple[str, ...] = (
    "left",
    "front_left",
    "center_left",
    "center_right",
    "front_right",
    "right",
)


def members(packet_id: int) -> tuple[int, ...]:
    """The single-value packets a packet ID stands for (itself, or a group's members)."""
    if packet_id in PACKETS:
        return (packet_id,)
    if packet_id in GROUPS:
        return GROUPS[packet_id]
    message = f"unknown sensor packet ID {packet_id!r}; valid: 7-58 and groups {sorted(GROUPS)}"
    raise ProtocolError(message)


def packet_size(packet_id: int) -> int:
    """Data bytes of a packet or group."""
    return sum(PACKETS[m].size for m in members(packet_id))


def encode_value(packet_id: int, value: int) -> bytes:
    """The data bytes of a single-value packet, high byte first."""
    spec = PACKETS.get(packet_id)
    if spec is None:
        message = f"unknown single-value packet ID {packet_id!r} (valid: 7-58)"
        raise ProtocolError(message)
    return _int_bytes(f"packet {packet_id} ({spec.name})", value, spec.size, spec.signed)


def decode_value(packet_id: int, data: bytes | bytearray | memoryview) -> int:
    """The value of a single-value packet from its data bytes."""
    spec = PACKETS.get(packet_id)
    if spec is None:
        message = f"unknown single-value packet ID {packet_id!r} (valid: 7-58)"
        raise ProtocolError(message)
    if len(data) != spec.size:
        message = f"packet {packet_id} ({spec.name}) has {spec.size} data bytes, got {len(data)}"
        raise ProtocolError(message)
    return int.from_bytes(bytes(data), "big", signed=spec.signed)


def decode_packets(ids: Iterable[int], data: bytes | bytearray | memoryview) -> dict[int, int]:
    """Values of the single-value packets in a Sensors or Query List reply.

    The reply is the raw data of the requested packets (groups expanded) concatenated
    in request order, without IDs or checksum ([SPEC] p. 21).
    """
    flat = [m for packet_id in ids for m in members(packet_id)]
    expected = sum(PACKETS[m].size for m in flat)
    if len(data) != expected:
        message = f"sensor reply for packets {flat} needs {expected} bytes, got {len(data)}"
        raise ProtocolError(message)
    out: dict[int, int] = {}
    offset = 0
    view = bytes(data)
    for m in flat:
        size = PACKETS[m].size
        out[m] = decode_value(m, view[offset : offset + size])
        offset += size
    return out


def encode_packets(ids: Iterable[int], values: Mapping[int, int]) -> bytes:
    """The raw reply to Sensors / Query List for ``ids`` (missing values are 0)."""
    return b"".join(
        encode_value(m, values.get(m, 0)) for packet_id in ids for m in members(packet_id)
    )


def stream_frame_size(ids: Sequence[int]) -> int:
    """Bytes of one stream frame for ``ids``: header, n, IDs, data, checksum."""
    return 3 + sum(1 + packet_size(i) for i in ids)


def max_stream_bytes(baud: int) -> int:
    """Frame bytes that fit one 15 ms slot at ``baud`` (10 bits a byte; 172 at 115200)."""
    return int(STREAM_PERIOD * baud / 10)


def checksum(data: bytes | bytearray) -> int:
    """The byte that makes the sum of ``data`` plus itself 0 mod 256 ([SPEC] p. 22)."""
    return (-sum(data)) & 0xFF


def encode_stream_frame(ids: Sequence[int], values: Mapping[int, int]) -> bytes:
    """One stream frame ``[19][n][id][data]...[checksum]`` for ``ids`` (missing values 0)."""
    body = bytearray()
    for packet_id in ids:
        body.append(_byte(f"stream packet ID {packet_id!r}", packet_id))
        body += encode_packets((packet_id,), values)
    if len(body) > 255:
        message = f"a stream of packets {list(ids)} needs n = {len(body)} > 255 bytes"
        raise ProtocolError(message)
    frame = bytearray((STREAM_HEADER, len(body))) + body
    frame.append(checksum(frame))
    return bytes(frame)


# --------------------------------------------------------------------------- commands


def _int_bytes(what: str, value: int, size: int, signed: bool) -> bytes:
    if isinstance(value, bool) or not isinstance(value, int):
        message = f"{what}: expected an integer, got {value!r}"
        raise ProtocolError(message)
    try:
        return value.to_bytes(size, "big", signed=signed)
    except OverflowError:
        bits = 8 * size
        lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
        message = f"{what}: {value!r} does not fit {bits} bits ({lo}..{hi})"
        raise ProtocolError(message) from None


def _byte(what: str, value: int) -> int:
    return _int_bytes(what, value, 1, False)[0]


def _s16(what: str, value: int, lo: int, hi: int) -> bytes:
    if isinstance(value, bool) or not isinstance(value, int):
        message = f"{what}: expected an integer, got {value!r}"
        raise ProtocolError(message)
    if not lo <= value <= hi:
        message = f"{what}: {value!r} is outside {lo}..{hi}"
        raise ProtocolError(message)
    return value.to_bytes(2, "big", signed=True)


def encode_start() -> bytes:
    """Start (128): the OI starts, Passive mode."""
    return bytes((Opcode.START,))


def encode_reset() -> bytes:
    """Reset (7): as if the battery were reinserted; the robot prints its banner, mode Off."""
    return bytes((Opcode.RESET,))


def encode_stop() -> bytes:
    """Stop (173): streams stop, the OI stops, mode Off."""
    return bytes((Opcode.STOP,))


def encode_safe() -> bytes:
    """Safe (131): full control except the cliff, wheel-drop and charger safety."""
    return bytes((Opcode.SAFE,))


def encode_full() -> bytes:
    """Full (132): complete control, no safety."""
    return bytes((Opcode.FULL,))


def encode_mode(mode: OIMode) -> bytes:
    """The command that enters ``mode`` (Passive is entered with Start; Off with Stop)."""
    table = {
        OIMode.OFF: Opcode.STOP,
        OIMode.PASSIVE: Opcode.START,
        OIMode.SAFE: Opcode.SAFE,
        OIMode.FULL: Opcode.FULL,
    }
    return bytes((table[OIMode(mode)],))


def encode_seek_dock() -> bytes:
    """Seek Dock (143): drive onto the dock when its beams are seen; Passive."""
    return bytes((Opcode.SEEK_DOCK,))


def encode_baud(code: int) -> bytes:
    """Baud (129) with a baud code 0-11 (11 = 115200); wait 100 ms before the next command."""
    if code not in BAUD_CODES:
        message = f"baud code must be one of 0-11 ({BAUD_CODES}), got {code!r}"
        raise ProtocolError(message)
    return bytes((Opcode.BAUD, code))


def encode_drive(velocity_mm_s: int, radius_mm: int) -> bytes:
    """Drive (137): average velocity -500..500 mm/s along a turn of radius -2000..2000 mm.

    Positive radius turns left; the special radii :data:`RADIUS_STRAIGHT` (0x8000) and
    :data:`RADIUS_STRAIGHT_ALT` (0x7FFF) drive straight, :data:`RADIUS_TURN_CW` (-1) and
    :data:`RADIUS_TURN_CCW` (+1) turn in place. The spec's example, -200 mm/s at 500 mm,
    is ``[137][255][56][1][244]``.
    """
    v = _s16("Drive velocity (mm/s)", velocity_mm_s, -MAX_WHEEL_SPEED_MM_S, MAX_WHEEL_SPEED_MM_S)
    if radius_mm in (RADIUS_STRAIGHT, RADIUS_STRAIGHT_ALT):
        r = _int_bytes("Drive radius (mm)", radius_mm, 2, True)
    else:
        r = _s16("Drive radius (mm)", radius_mm, -MAX_RADIUS_MM, MAX_RADIUS_MM)
    return bytes((Opcode.DRIVE,)) + v + r


def encode_drive_direct(*, right_mm_s: int, left_mm_s: int) -> bytes:
    """Drive Direct (145): ``[145][right hi][right lo][left hi][left lo]`` (right wheel first)."""
    lim = MAX_WHEEL_SPEED_MM_S
    right = _s16("Drive Direct right velocity (mm/s)", right_mm_s, -lim, lim)
    left = _s16("Drive Direct left velocity (mm/s)", left_mm_s, -lim, lim)
    return bytes((Opcode.DRIVE_DIRECT,)) + right + left


def encode_drive_pwm(*, right: int, left: int) -> bytes:
    """Drive PWM (146): raw wheel PWM -255..255, right wheel first."""
    return (
        bytes((Opcode.DRIVE_PWM,))
        + _s16("Drive PWM right", right, -255, 255)
        + _s16("Drive PWM left", left, -255, 255)
    )


def encode_leds(bits: int, power_color: int, power_intensity: int) -> bytes:
    """LEDs (139): bit0 debris, bit1 spot, bit2 dock, bit3 check robot; power colour 0
    (green)-255 (red) and intensity 0-255."""
    if not 0 <= bits <= 15:
        message = f"LEDs bits must be 0-15 (debris, spot, dock, check robot), got {bits!r}"
        raise ProtocolError(message)
    return bytes(
        (
            Opcode.LEDS,
            bits,
            _byte("LEDs power colour", power_color),
            _byte("LEDs power intensity", power_intensity),
        )
    )


def encode_song(number: int, notes: Sequence[tuple[int, int]]) -> bytes:
    """Song (140): song 0-4 of 1-16 (MIDI note 31-127, duration in 1/64 s) pairs."""
    if not 0 <= number <= 4:
        message = f"song number must be 0-4, got {number!r}"
        raise ProtocolError(message)
    if not 1 <= len(notes) <= 16:
        message = f"a song has 1-16 notes, got {len(notes)}"
        raise ProtocolError(message)
    out = bytearray((Opcode.SONG, number, len(notes)))
    for k, (note, duration) in enumerate(notes):
        out.append(_byte(f"song note {k}", note))
        out.append(_byte(f"song note {k} duration (1/64 s)", duration))
    return bytes(out)


def encode_play(number: int) -> bytes:
    """Play (141): play song 0-4 (Safe or Full only)."""
    if not 0 <= number <= 4:
        message = f"song number must be 0-4, got {number!r}"
        raise ProtocolError(message)
    return bytes((Opcode.PLAY, number))


def _check_ids(what: str, ids: Sequence[int]) -> None:
    if not 1 <= len(ids) <= 255:
        message = f"{what}: 1-255 packet IDs, got {len(ids)}"
        raise ProtocolError(message)
    for packet_id in ids:
        members(packet_id)  # raises on unknown IDs


def encode_sensors(packet_id: int) -> bytes:
    """Sensors (142): one reply with the packet's (or group's) raw data bytes."""
    members(packet_id)
    return bytes((Opcode.SENSORS, packet_id))


def encode_query_list(ids: Sequence[int]) -> bytes:
    """Query List (149): one reply with the raw data of ``ids`` in that order."""
    _check_ids("Query List", ids)
    return bytes((Opcode.QUERY_LIST, len(ids), *ids))


def encode_stream(ids: Sequence[int]) -> bytes:
    """Stream (148): a frame of ``ids`` every 15 ms ([SPEC] p. 21)."""
    _check_ids("Stream", ids)
    return bytes((Opcode.STREAM, len(ids), *ids))


def encode_pause_resume_stream(resume: bool) -> bytes:
    """Pause/Resume Stream (150): 0 pauses and keeps the list, 1 resumes it."""
    return bytes((Opcode.PAUSE_RESUME_STREAM, 1 if resume else 0))


# --------------------------------------------------------------------------- parsing commands


def data_length(opcode: int, head: bytes | bytearray) -> int | None:
    """Data bytes that follow ``opcode``, given the data bytes ``head`` received so far.

    Returns None while the count is not yet known (Song, Stream and Query List announce
    theirs in a later byte) and -1 for an unknown opcode.
    """
    if opcode in FIXED_DATA_BYTES:
        return FIXED_DATA_BYTES[opcode]
    if opcode == Opcode.SONG:
        # [140][song #][N][note, duration] * N
        return None if len(head) < 2 else 2 + 2 * head[1]
    if opcode in (Opcode.STREAM, Opcode.QUERY_LIST):
        return None if len(head) < 1 else 1 + head[0]
    return -1


@dataclass(frozen=True, slots=True)
class Command:
    """One complete command as the robot received it."""

    opcode: int
    data: bytes


class CommandParser:
    """The robot's side of the wire: bytes in, complete commands out.

    A command is held back until all its data bytes have arrived ([SPEC] p. 8), so a
    truncated command swallows the following bytes as data, as on the real robot.
    Bytes that are not an opcode are skipped and counted in :attr:`unknown`.
    """

    def __init__(self) -> None:
        self._opcode: int | None = None
        self._data = bytearray()
        self.unknown = 0

    @property
    def waiting(self) -> bool:
        """Whether a command is waiting for more data bytes."""
        return self._opcode is not None

    def feed(self, data: bytes | bytearray) -> list[Command]:
        """Feed received bytes; the commands they complete, in order."""
        out: list[Command] = []
        for byte in data:
            if self._opcode is None:
                if data_length(byte, b"") == -1:
                    self.unknown += 1
                    continue
                self._opcode = byte
                self._data.clear()
            else:
                self._data.append(byte)
            need = data_length(self._opcode, self._data)
            if need is not None and len(self._data) >= need:
                out.append(Command(self._opcode, bytes(self._data)))
                self._opcode = None
                self._data.clear()
        return out

    def clear(self) -> None:
        """Drop a partly received command (the robot's reset)."""
        self._opcode = None
        self._data.clear()


# --------------------------------------------------------------------------- stream framing


@dataclass(frozen=True, slots=True)
class StreamFrame:
    """One checked stream frame.

    Attributes:
        values: single-value packet ID -> value (groups expanded), protocol units.
        raw: the frame's bytes, header to checksum.
    """

    values: dict[int, int]
    raw: bytes


@dataclass(slots=True)
class FramerStats:
    """Counters of a :class:`StreamFramer`.

    Attributes:
        frames: good frames returned.
        bad_checksum: candidate frames (right header, length and IDs) whose checksum failed.
        bad_layout: headers followed by a wrong length byte or wrong IDs.
        skipped_bytes: bytes discarded while looking for a header (text, noise).
    """

    frames: int = 0
    bad_checksum: int = 0
    bad_layout: int = 0
    skipped_bytes: int = 0


class StreamFramer:
    """Finds Stream (148) frames in a byte stream and checks them.

    ``ids`` is the list the Stream command asked for, so the expected length byte
    and the ID at each position are known: a header 19 is accepted only when the
    length byte, every ID and the checksum agree. On any mismatch only that header
    byte is dropped and the search resumes at the next byte, so a false 19 (a data
    value, a corrupted byte) never hides the real frame after it. Bytes outside
    frames (the reset banner, charging messages, noise) are kept in a bounded buffer
    for :meth:`take_text`.

    Args:
        ids: the streamed packet IDs, in the order of the Stream command.
        text_limit: at most this many discarded bytes are kept for :meth:`take_text`.
    """

    def __init__(self, ids: Sequence[int], text_limit: int = 4096) -> None:
        _check_ids("StreamFramer", ids)
        self.ids = tuple(ids)
        self._layout: list[tuple[int, int, tuple[int, ...]]] = []  # (offset of ID, id, members)
        offset = 2
        for packet_id in self.ids:
            self._layout.append((offset, packet_id, members(packet_id)))
            offset += 1 + packet_size(packet_id)
        self.n_bytes = offset - 2
        if self.n_bytes > 255:
            message = f"StreamFramer: packets {list(ids)} need n = {self.n_bytes} > 255 bytes"
            raise ProtocolError(message)
        self.frame_size = self.n_bytes + 3
        self._buffer = bytearray()
        self._text = bytearray()
        self._text_limit = text_limit
        self.stats = FramerStats()

    def feed(self, data: bytes | bytearray) -> list[StreamFrame]:
        """Feed received bytes (any split); the complete good frames they finish."""
        self._buffer += data
        out: list[StreamFrame] = []
        buf = self._buffer
        while True:
            start = buf.find(STREAM_HEADER)
            if start < 0:
                self._discard(len(buf))
                break
            if start:
                self._discard(start)
            if len(buf) < 2:
                break
            if buf[1] != self.n_bytes:
                self.stats.bad_layout += 1
                self._discard(1)
                continue
            if len(buf) < self.frame_size:
                # IDs that have arrived can already reject a false header
                if not self._ids_match(buf, len(buf)):
                    self.stats.bad_layout += 1
                    self._discard(1)
                    continue
                break
            if not self._ids_match(buf, self.frame_size):
                self.stats.bad_layout += 1
                self._discard(1)
                continue
            frame = bytes(buf[: self.frame_size])
            if sum(frame) & 0xFF:
                self.stats.bad_checksum += 1
                self._discard(1)
                continue
            del buf[: self.frame_size]
            self.stats.frames += 1
            out.append(StreamFrame(self._decode(frame), frame))
        return out

    def _ids_match(self, buf: bytearray, available: int) -> bool:
        for offset, packet_id, _ in self._layout:
            if offset >= available:
                return True
            if buf[offset] != packet_id:
                return False
        return True

    def _decode(self, frame: bytes) -> dict[int, int]:
        values: dict[int, int] = {}
        for offset, _, packet_members in self._layout:
            pos = offset + 1
            for m in packet_members:
                size = PACKETS[m].size
                values[m] = int.from_bytes(frame[pos : pos + size], "big", signed=PACKETS[m].signed)
                pos += size
        return values

    def _discard(self, count: int) -> None:
        self.stats.skipped_bytes += count
        room = self._text_limit - len(self._text)
        if room > 0:
            self._text += self._buffer[: min(count, room)]
        del self._buffer[:count]

    @property
    def pending(self) -> int:
        """Bytes held while waiting for the rest of a possible frame."""
        return len(self._buffer)

    def take_text(self) -> bytes:
        """The bytes discarded outside frames since the last call (text, noise)."""
        text = bytes(self._text)
        self._text.clear()
        return text

    def reset(self) -> None:
        """Forget buffered bytes (after reopening the port)."""
        self._buffer.clear()
        self._text.clear()


__all__ = [
    "BAUD_CODES",
    "BUMP_LEFT",
    "BUMP_RIGHT",
    "DEFAULT_BAUD",
    "FIXED_DATA_BYTES",
    "GROUPS",
    "LIGHT_BUMPER_BITS",
    "MAX_RADIUS_MM",
    "MAX_WHEEL_SPEED_MM_S",
    "PACKETS",
    "PACKET_IDS",
    "RADIUS_STRAIGHT",
    "RADIUS_STRAIGHT_ALT",
    "RADIUS_TURN_CCW",
    "RADIUS_TURN_CW",
    "STREAM_HEADER",
    "STREAM_PERIOD",
    "WHEEL_DROP_LEFT",
    "WHEEL_DROP_RIGHT",
    "Command",
    "CommandParser",
    "FramerStats",
    "OIMode",
    "Opcode",
    "PacketSpec",
    "StreamFrame",
    "StreamFramer",
    "checksum",
    "data_length",
    "decode_packets",
    "decode_value",
    "encode_baud",
    "encode_drive",
    "encode_drive_direct",
    "encode_drive_pwm",
    "encode_full",
    "encode_leds",
    "encode_mode",
    "encode_packets",
    "encode_pause_resume_stream",
    "encode_play",
    "encode_query_list",
    "encode_reset",
    "encode_safe",
    "encode_seek_dock",
    "encode_sensors",
    "encode_song",
    "encode_start",
    "encode_stop",
    "encode_stream",
    "encode_stream_frame",
    "encode_value",
    "max_stream_bytes",
    "members",
    "packet_size",
    "stream_frame_size",
]
