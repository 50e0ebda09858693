"""The Open Interface at byte level: encoders against the spec, parsers against garbage."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robot.create2 import protocol as oi
from robot.create2.sensors import STREAM_PACKETS, sensor_state
from robot.errors import ProtocolError

FUZZ = settings(max_examples=300, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


# ---------------------------------------------------------------- commands, byte-exact


def test_drive_matches_the_spec_example_reverse_200_at_radius_500():
    # [SPEC] p. 13: "-200 mm/s while turning at a radius of 500 mm: [137] [255] [56] [1] [244]"
    assert list(oi.encode_drive(-200, 500)) == [137, 255, 56, 1, 244]


def test_drive_special_radii_are_encoded_as_the_spec_lists_them():
    assert oi.encode_drive(100, oi.RADIUS_STRAIGHT)[3:] == b"\x80\x00"
    assert oi.encode_drive(100, oi.RADIUS_STRAIGHT_ALT)[3:] == b"\x7f\xff"
    assert oi.encode_drive(100, oi.RADIUS_TURN_CW)[3:] == b"\xff\xff"
    assert oi.encode_drive(100, oi.RADIUS_TURN_CCW)[3:] == b"\x00\x01"


def test_drive_direct_sends_the_right_wheel_first():
    # [SPEC] p. 14: [145][Right hi][Right lo][Left hi][Left lo]
    assert list(oi.encode_drive_direct(right_mm_s=500, left_mm_s=-1)) == [145, 1, 244, 255, 255]


@pytest.mark.parametrize(
    ("call", "fragment"),
    [
        (lambda: oi.encode_drive(501, 0), "Drive velocity"),
        (lambda: oi.encode_drive(0, 2001), "Drive radius"),
        (lambda: oi.encode_drive_direct(right_mm_s=0, left_mm_s=-501), "left velocity"),
        (lambda: oi.encode_drive_direct(right_mm_s=1.5, left_mm_s=0), "expected an integer"),  # type: ignore[arg-type]
        (lambda: oi.encode_baud(12), "baud code"),
        (lambda: oi.encode_stream([7, 99]), "unknown sensor packet ID 99"),
        (lambda: oi.encode_song(5, [(60, 32)]), "song number"),
        (lambda: oi.encode_leds(16, 0, 0), "LEDs bits"),
    ],
)
def test_out_of_range_command_values_are_refused_with_the_field_named(call, fragment):
    with pytest.raises(ProtocolError, match=fragment):
        call()


def test_mode_commands_are_single_opcodes():
    assert oi.encode_start() == b"\x80"
    assert oi.encode_safe() == b"\x83"
    assert oi.encode_full() == b"\x84"
    assert oi.encode_stop() == b"\xad"
    assert oi.encode_reset() == b"\x07"
    assert oi.encode_mode(oi.OIMode.PASSIVE) == b"\x80"


def test_stream_and_query_commands_carry_their_count():
    assert list(oi.encode_stream([29, 13])) == [148, 2, 29, 13]
    assert list(oi.encode_query_list([7, 13])) == [149, 2, 7, 13]  # [SPEC] p. 21 example
    assert list(oi.encode_pause_resume_stream(False)) == [150, 0]
    assert list(oi.encode_sensors(100)) == [142, 100]


def test_leds_and_song_match_the_spec_layout():
    assert list(oi.encode_leds(4, 0, 128)) == [139, 4, 0, 128]  # [SPEC] p. 16 example
    assert list(oi.encode_song(0, [(60, 32), (62, 16)])) == [140, 0, 2, 60, 32, 62, 16]


# ---------------------------------------------------------------- packet table


def test_group_sizes_match_the_spec_table():
    # [SPEC] p. 37: each group's size in bytes
    expected = {0: 26, 1: 10, 2: 6, 3: 10, 4: 14, 5: 12, 6: 52, 100: 80, 101: 28, 106: 12, 107: 9}
    assert {g: oi.packet_size(g) for g in oi.GROUPS} == expected


def test_unused_packets_32_and_33_are_one_and_two_bytes():
    # pycreate2 lists both as 3 bytes; group 4 (14 bytes) only adds up with 1 and 2
    assert oi.packet_size(32) == 1
    assert oi.packet_size(33) == 2


def test_signed_packets_decode_negative_values():
    assert oi.decode_value(23, b"\xff\x38") == -200  # current, mA
    assert oi.decode_value(22, b"\xff\x38") == 65336  # voltage is unsigned
    assert oi.decode_value(43, b"\x80\x00") == -32768  # encoder counts


def test_sensors_reply_decodes_a_group_in_member_order():
    values = {p: k for k, p in enumerate(oi.GROUPS[1])}
    raw = oi.encode_packets([1], values)
    assert len(raw) == 10
    assert oi.decode_packets([1], raw) == values


def test_decoding_a_short_reply_names_the_packets_and_the_sizes():
    with pytest.raises(ProtocolError, match="needs 3 bytes, got 2"):
        oi.decode_packets([7, 43], b"\x00\x01")


# ---------------------------------------------------------------- stream frames


def test_the_spec_stream_example_is_a_valid_frame():
    # [SPEC] p. 22: [148] [2] [29] [13] streams "19 5 29 2 25 13 0 163". The spec's text
    # reads the data bytes "2 25" as 0x0225 = 549, but its checksum (sum = 256) treats
    # 25 as decimal, so the bytes on the wire decode to 2 * 256 + 25 = 537.
    example = bytes([19, 5, 29, 2, 25, 13, 0, 163])
    assert sum(example) % 256 == 0
    frames = oi.StreamFramer([29, 13]).feed(example)
    assert [f.values for f in frames] == [{29: 537, 13: 0}]
    assert oi.encode_stream_frame([29, 13], {29: 537, 13: 0}) == example


def test_a_frame_with_549_as_the_spec_means_it_has_checksum_151():
    frame = oi.encode_stream_frame([29, 13], {29: 549, 13: 0})
    assert list(frame) == [19, 5, 29, 2, 37, 13, 0, 151]


def _frames(count: int, seed: int = 0) -> list[bytes]:
    import numpy as np

    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        values = {}
        for p in STREAM_PACKETS:
            spec = oi.PACKETS[p]
            bits = 8 * spec.size
            lo, hi = (
                (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if spec.signed else (0, (1 << bits) - 1)
            )
            values[p] = int(rng.integers(lo, hi + 1))
        values[35] = int(rng.integers(0, 4))
        out.append(oi.encode_stream_frame(STREAM_PACKETS, values))
    return out


def test_frames_split_at_every_position_still_parse():
    frames = _frames(3)
    data = b"".join(frames)
    for cut in range(len(data) + 1):
        framer = oi.StreamFramer(STREAM_PACKETS)
        got = framer.feed(data[:cut]) + framer.feed(data[cut:])
        assert [f.raw for f in got] == frames, cut


def test_framer_resynchronises_after_a_corrupted_byte():
    frames = _frames(3, seed=1)
    bad = bytearray(frames[1])
    bad[10] ^= 0x40
    framer = oi.StreamFramer(STREAM_PACKETS)
    got = framer.feed(frames[0] + bytes(bad) + frames[2])
    assert [f.raw for f in got] == [frames[0], frames[2]]
    assert framer.stats.bad_checksum + framer.stats.bad_layout >= 1


def test_framer_resynchronises_after_a_dropped_byte():
    frames = _frames(4, seed=2)
    damaged = frames[1][:5] + frames[1][6:]
    framer = oi.StreamFramer(STREAM_PACKETS)
    got = framer.feed(frames[0] + damaged + frames[2] + frames[3])
    assert [f.raw for f in got] == [frames[0], frames[2], frames[3]]


def test_framer_skips_the_reset_banner_and_keeps_it_as_text():
    frames = _frames(2, seed=3)
    banner = b"bl-start\r\nRoomba by iRobot!\r\nr3-robot/tags/release-stm32-3.7.7:6913 CLEAN\r\n"
    framer = oi.StreamFramer(STREAM_PACKETS)
    got = framer.feed(frames[0] + banner + frames[1])
    assert [f.raw for f in got] == frames
    assert framer.take_text() == banner
    assert framer.stats.skipped_bytes == len(banner)


def test_a_false_header_inside_the_data_does_not_hide_the_next_frame():
    # a frame whose data contains 19 followed by the right length byte
    values = dict.fromkeys(STREAM_PACKETS, 0)
    values[43] = (19 << 8) | 44  # left counts bytes: 19, 44 (= n of the real frame)
    frame = oi.encode_stream_frame(STREAM_PACKETS, values)
    assert bytes([19, 44]) in frame[2:]
    framer = oi.StreamFramer(STREAM_PACKETS)
    # start mid-frame, so the first header seen is the false one in the data
    got = framer.feed(frame[10:] + frame + frame)
    assert [f.raw for f in got] == [frame, frame]


@FUZZ
@given(st.binary(max_size=600))
def test_arbitrary_garbage_never_crashes_and_never_yields_a_bad_frame(garbage):
    framer = oi.StreamFramer(STREAM_PACKETS)
    for frame in framer.feed(garbage):
        assert sum(frame.raw) % 256 == 0
        assert frame.raw[0] == 19 and frame.raw[1] == framer.n_bytes
        assert len(frame.raw) == framer.frame_size
        if frame.values[35] <= 3:
            assert sensor_state(frame.values, 0.0).oi_mode == frame.values[35]


@FUZZ
@given(
    st.lists(st.binary(max_size=40).map(lambda b: b.replace(b"\x13", b"")), min_size=4, max_size=4)
)
def test_frames_between_noise_without_header_bytes_are_all_recovered(noise):
    frames = _frames(3, seed=4)
    data = noise[0] + frames[0] + noise[1] + frames[1] + noise[2] + frames[2] + noise[3]
    framer = oi.StreamFramer(STREAM_PACKETS)
    got = framer.feed(data)
    assert [f.raw for f in got] == frames


@FUZZ
@given(st.binary(max_size=200), st.integers(min_value=1, max_value=60))
def test_frames_after_arbitrary_garbage_fed_in_chunks_are_recovered(garbage, chunk):
    # the 8-bit checksum cannot rule out a false frame inside random garbage, but the
    # real frames that follow must all come out, whatever the read sizes
    frames = _frames(2, seed=5)
    data = garbage + frames[0] + frames[1]
    framer = oi.StreamFramer(STREAM_PACKETS)
    got = []
    for k in range(0, len(data), chunk):
        got += framer.feed(data[k : k + chunk])
    raws = [f.raw for f in got]
    assert raws[-2:] == frames


def test_group_ids_in_a_stream_are_expanded():
    values = {p: 1 for p in oi.GROUPS[2]}
    frame = oi.encode_stream_frame([2], values)
    assert len(frame) == 3 + 1 + 6
    assert oi.StreamFramer([2]).feed(frame)[0].values == values


# ---------------------------------------------------------------- the robot's command parser


def test_command_parser_waits_for_all_data_bytes():
    parser = oi.CommandParser()
    assert parser.feed(bytes([137, 255, 56])) == []
    assert parser.waiting
    assert parser.feed(bytes([1, 244])) == [oi.Command(137, bytes([255, 56, 1, 244]))]


def test_a_truncated_command_swallows_the_next_opcode_as_data():
    # [SPEC] p. 8: the robot waits until all the data bytes have arrived
    parser = oi.CommandParser()
    commands = parser.feed(bytes([145, 0, 100]) + bytes([128, 131]) + bytes([128]))
    assert commands == [oi.Command(145, bytes([0, 100, 128, 131])), oi.Command(128, b"")]


def test_variable_length_commands_use_their_announced_count():
    parser = oi.CommandParser()
    song = oi.encode_song(1, [(60, 10), (64, 10), (67, 20)])
    stream = oi.encode_stream([7, 43, 44])
    assert parser.feed(song + stream) == [
        oi.Command(140, song[1:]),
        oi.Command(148, stream[1:]),
    ]


@FUZZ
@given(st.binary(max_size=300))
def test_command_parser_accepts_any_bytes_and_returns_well_formed_commands(data):
    parser = oi.CommandParser()
    for command in parser.feed(data):
        need = oi.data_length(command.opcode, command.data)
        assert need is not None and need == len(command.data)


_DAMAGE = st.sampled_from(["intact", "flip", "drop", "text"])


@FUZZ
@given(st.lists(st.tuples(_DAMAGE, st.integers(min_value=0, max_value=46)), min_size=2, max_size=6))
def test_damaged_frames_are_rejected_and_intact_neighbours_survive(plan):
    frames = _frames(len(plan), seed=6)
    data = bytearray()
    for frame, (damage, pos) in zip(frames, plan):
        raw = bytearray(frame)
        if damage == "flip":
            raw[pos] ^= 0x5A
        elif damage == "drop":
            del raw[pos]
        elif damage == "text":
            raw = bytearray(b"bat: min 0 sec 1 mV 15000\r\n") + raw
        data += raw
    framer = oi.StreamFramer(STREAM_PACKETS)
    got = [f.raw for f in framer.feed(bytes(data))]
    for raw in got:
        assert sum(raw) % 256 == 0 and len(raw) == framer.frame_size
    for k, (frame, (damage, _)) in enumerate(zip(frames, plan)):
        # a frame damaged at its tail can borrow the next header and pass an 8-bit
        # checksum by chance (1 in 256); every other intact frame must come through
        previous_ok = k == 0 or plan[k - 1][0] in ("intact", "text")
        if damage in ("intact", "text") and previous_ok:
            assert frame in got
