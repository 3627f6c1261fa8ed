"""Protocol 2.0 framing of the emulator, checked against the e-Manual and dynamixel-sdk."""

import random

from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

from backends.hardware import protocol as p


def test_crc_matches_the_emanual_ping_example():
    # e-Manual, Protocol 2.0, Ping instruction to ID 1: FF FF FD 00 01 03 00 01 19 4E
    assert p.build_packet(1, p.INST_PING) == bytes.fromhex("FFFFFD0001030001194E")
    assert p.crc16(bytes.fromhex("FFFFFD00010300 01".replace(" ", ""))) == 0x4E19


def test_crc_matches_the_sdk_on_random_data():
    sdk = Protocol2PacketHandler()
    rng = random.Random(3)
    for _ in range(200):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60)))
        assert p.crc16(data) == sdk.updateCRC(0, list(data), len(data))


def test_stuffing_adds_fd_after_a_header_inside_the_body_and_round_trips():
    params = bytes([0x10, 0xFF, 0xFF, 0xFD, 0x20])
    packet = p.build_packet(1, p.INST_WRITE, params)
    assert bytes([0xFF, 0xFF, 0xFD, 0xFD]) in packet[7:]
    assert packet[5] | packet[6] << 8 == 1 + len(params) + 1 + 2  # inst + params + FD + crc
    (parsed,) = p.PacketParser().feed(packet)
    assert parsed.crc_ok and parsed.params == params and parsed.instruction == p.INST_WRITE


def test_parser_reassembles_split_packets_skips_garbage_and_flags_bad_crc():
    a = p.build_packet(3, p.INST_READ, bytes([132, 0, 4, 0]))
    b = bytearray(p.build_packet(4, p.INST_PING))
    b[-1] ^= 0xFF
    stream = b"\x00\x12\xff" + a + bytes(b)
    parser = p.PacketParser()
    got = []
    for i in range(0, len(stream), 3):
        got += parser.feed(stream[i : i + 3])
    assert [(g.dxl_id, g.crc_ok) for g in got] == [(3, True), (4, False)]
