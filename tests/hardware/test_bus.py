"""The servo bus on the real dynamixel-sdk against the pty emulator."""

import time

import pytest

from backends.base import BackendError
from backends.hardware import control_table as ct
from backends.hardware.bus import BusError, DynamixelBus
from backends.hardware.calibration import JOINT_IDS
from backends.hardware.emulator import EmulatedServo, ServoBusEmulator, rx150_servos
from tests.hardware.support import LATENCY_MS, open_bus


def test_identify_finds_all_six_servos_with_their_state(emulator):
    emulator.servos[3].position = 1900.0
    emulator.servos[3].temperature_c = 44
    bus = open_bus(emulator)
    found, missing = bus.identify()
    assert missing == []
    assert [(s.dxl_id, s.name, s.model) for s in found] == [
        (1, "waist", "XM430-W350"),
        (2, "shoulder", "XM430-W350"),
        (3, "elbow", "XM430-W350"),
        (4, "wrist_angle", "XM430-W350"),
        (5, "wrist_rotate", "XM430-W350"),
        (6, "gripper", "XM430-W350"),
    ]
    elbow = found[2]
    assert (elbow.position, elbow.temperature_c, elbow.voltage_v, elbow.firmware) == (
        1900,
        44,
        pytest.approx(12.0),
        48,
    )
    # round trip, for the report (not asserted: timing depends on the machine)
    t = time.perf_counter()
    for _ in range(50):
        bus.ping(1)
    print(f"ping round trip {(time.perf_counter() - t) / 50 * 1e3:.3f} ms")
    bus.close()


def test_configure_writes_modes_and_limits_with_torque_off(emulator):
    bus = open_bus(emulator)
    bus.set_torque(JOINT_IDS.values(), True)
    modes = {i: ct.MODE_POSITION for i in range(1, 6)} | {6: ct.MODE_CURRENT_BASED_POSITION}
    bus.configure(modes, {6: 300}, {2: (900, 3200)})
    s = emulator.servos
    assert [s[i].mode for i in range(1, 7)] == [3, 3, 3, 3, 3, 5]
    assert s[6].peek(ct.CURRENT_LIMIT) == 300
    assert (s[2].peek(ct.MIN_POSITION_LIMIT), s[2].peek(ct.MAX_POSITION_LIMIT)) == (900, 3200)
    assert all(v == 0 for v in emulator.torque_enabled().values())


def test_eeprom_write_with_torque_on_is_refused_by_the_servo(emulator):
    bus = open_bus(emulator)
    bus.write(2, ct.TORQUE_ENABLE, 1)
    with pytest.raises(BusError, match=r"servo ID 2 \(shoulder\).*refused.*not available"):
        bus.write(2, ct.OPERATING_MODE, ct.MODE_CURRENT_BASED_POSITION)
    assert emulator.servos[2].mode == ct.MODE_POSITION


def test_sync_write_moves_servos_and_sync_read_sees_them_arrive(emulator):
    bus = open_bus(emulator)
    bus.set_torque(JOINT_IDS.values(), True)
    goals = {i: 2048 + 100 * i for i in range(1, 7)}
    bus.sync_write(ct.GOAL_POSITION, goals)
    rows = bus.sync_read([ct.PRESENT_POSITION, ct.PRESENT_CURRENT], goals)
    first = {i: r[ct.PRESENT_POSITION] for i, r in rows.items()}
    # moving, at a finite speed: the farthest (600 ticks, 0.2 s) has not arrived (a host that
    # stalls between the write and the read may find the nearer ones there already)
    assert all(first[i] >= 2048 for i in goals) and first[6] < goals[6]
    time.sleep(0.3)  # 600 ticks at 3000 ticks/s take 0.2 s
    rows = bus.sync_read([ct.PRESENT_POSITION], goals)
    # arrived, but for gravity: a P-controlled arm joint settles a few ticks past its goal
    s = emulator.servos
    sagged = {i: g + round(s[i].joint_sign * s[i].sag_ticks) for i, g in goals.items()}
    assert {i: r[ct.PRESENT_POSITION] for i, r in rows.items()} == sagged
    assert sagged != goals


def test_corrupted_status_packets_are_retried_then_reported(emulator):
    bus = open_bus(emulator, retries=3)
    emulator.corrupt_next(2)  # two broken answers: the third attempt succeeds
    assert bus.read(1, ct.MODEL_NUMBER) == ct.XM430_W350
    emulator.corrupt_next(100)
    # a corrupt reply reads as "Incorrect status packet"; on a loaded machine the emulator's
    # corrupt reply can also come after the short test timeout: "no answer". Both name the ID.
    with pytest.raises(
        BusError, match=r"servo ID 4 \(wrist_angle\).*(Incorrect status packet|no answer)"
    ):
        bus.read(4, ct.PRESENT_POSITION)
    emulator.corrupt_next(3)  # a sync read retries too
    rows = bus.sync_read([ct.PRESENT_POSITION], [1, 2])
    assert rows[1][ct.PRESENT_POSITION] == 2048


def test_a_reply_that_waits_while_the_host_is_preempted_is_read_not_lost(emulator, monkeypatch):
    """The SDK reads, finds nothing yet, then asks whether the packet's time is up. A host
    preempted in between (a loaded laptop) finds the time up with the reply waiting."""
    bus = open_bus(emulator, retries=0)  # no retry hides a dropped reply
    port = bus._port
    read_port = port.readPort
    preempted = []

    def late_first_read(length: int) -> bytes:
        if not preempted:
            preempted.append(True)
            time.sleep(3 * port.packet_timeout / 1000)  # the reply arrives meanwhile
            return b""
        return read_port(length)

    monkeypatch.setattr(port, "readPort", late_first_read)
    assert bus.read(1, ct.MODEL_NUMBER) == ct.XM430_W350
    assert preempted


def test_ctrl_c_in_the_middle_of_a_reply_still_lets_torque_off_through(emulator, monkeypatch):
    bus = open_bus(emulator)
    bus.set_torque(JOINT_IDS.values(), True)
    port = bus._port
    read_port = port.readPort

    def interrupted(length: int) -> bytes:
        monkeypatch.setattr(port, "readPort", read_port)
        raise KeyboardInterrupt  # SIGINT lands while the SDK waits for the status packet

    monkeypatch.setattr(port, "readPort", interrupted)
    with pytest.raises(KeyboardInterrupt):
        bus.sync_read([ct.PRESENT_POSITION], JOINT_IDS.values())
    assert bus.torque_off_all() == []
    assert set(emulator.torque_enabled().values()) == {0}


def test_retries_wait_longer_each_time_then_the_servo_is_named(emulator, monkeypatch):
    emulator.silence([2])
    bus = open_bus(emulator, retries=3)
    waits: list[float] = []
    sleep = time.sleep
    monkeypatch.setattr(time, "sleep", lambda s: (waits.append(s), sleep(s)))
    with pytest.raises(BusError, match=r"servo ID 2 \(shoulder\).*no answer"):
        bus.read(2, ct.PRESENT_POSITION)
    # a late reply has had time to arrive, each servo's factory return delay (0.5 ms) included
    base = (2 * LATENCY_MS + 1 + 0.5 * 6) / 1000
    assert waits == pytest.approx([base, 2 * base, 4 * base])


def test_missing_servo_is_named(emulator):
    emulator.silence([3])
    bus = open_bus(emulator)
    with pytest.raises(BusError, match=rf"servo ID 3 \(elbow\) did not answer on {emulator.port}"):
        bus.require_all()
    with pytest.raises(BusError, match=r"sync read .*ID 3 \(elbow\).*no answer"):
        bus.sync_read([ct.PRESENT_POSITION], [1, 2, 3])


def test_servo_of_another_model_is_named():
    servos = rx150_servos()
    servos[3] = EmulatedServo(dxl_id=4, model_number=1060)
    with ServoBusEmulator(servos) as emu:
        bus = open_bus(emu)
        with pytest.raises(
            BusError,
            match=r"ID 4 \(wrist_angle\) is a XL430-W250 \(1060\), "
            r"expected XM430-W350 \(1020\)",
        ):
            bus.require_all()


def test_a_stock_arm_where_the_paper_arm_is_expected_names_each_servo():
    with ServoBusEmulator(rx150_servos(servos="stock")) as emu:
        bus = open_bus(emu, arm="paper")
        with pytest.raises(BusError) as info:
            bus.require_all()
    line = str(info.value)
    assert 'servos = "paper"' in line
    for i, name in ((4, "wrist_angle"), (5, "wrist_rotate"), (6, "gripper")):
        assert f"ID {i} ({name}) is a XL430-W250 (1060), expected XM430-W350 (1020)" in line
    assert "ID 3" not in line


def test_wrong_baud_rate_says_which_rate_answers(emulator):
    bus = open_bus(emulator, baudrate=57600)
    with pytest.raises(BusError, match=r"at 57600 bps; they answer at 1000000 bps"):
        bus.require_all()


def test_unsupported_baud_and_missing_port_are_one_clear_line(emulator):
    with pytest.raises(BusError, match=r"baud rate 12345 is not one a Dynamixel supports"):
        DynamixelBus(emulator.port, JOINT_IDS, baudrate=12345).open()
    with pytest.raises(BusError, match=r"cannot open serial port /dev/ttyNOPE7"):
        DynamixelBus("/dev/ttyNOPE7", JOINT_IDS, latency_ms=1).open()


def test_hardware_error_is_read_and_reported(emulator):
    bus = open_bus(emulator)
    emulator.set_hardware_error(2, 1 << 5)  # overload
    assert bus.hardware_errors() == {2: 1 << 5}
    with pytest.raises(BusError, match=r"ID 2 \(shoulder\).*hardware error: overload error"):
        bus.require_all()
    assert 2 in bus.alerts  # the status packets carried the alert bit
    with pytest.raises(BusError, match="refused"):
        bus.write(2, ct.TORQUE_ENABLE, 1)  # the firmware keeps torque off until a reboot
    bus.reboot(2)
    assert bus.hardware_errors() == {}


def test_close_disables_torque_on_every_servo_that_answers(emulator):
    bus = open_bus(emulator)
    bus.set_torque(JOINT_IDS.values(), True)
    emulator.silence([5])
    assert bus.close() == [5]
    torque = emulator.torque_enabled()
    assert [torque[i] for i in (1, 2, 3, 4, 6)] == [0, 0, 0, 0, 0]
    assert isinstance(BusError("x"), BackendError)


def test_a_late_reply_to_a_longer_read_is_not_a_sync_reads_answer(emulator):
    """The SDK slices the asked length from the first packet of the servo's ID: a late reply
    to a 10-byte current-and-position read, taken as a 1-byte Hardware Error Status, reported
    a fault no servo had (CI, a loaded host) and dropped the arm with torque off."""
    # the bus's retries: a 1-byte answer sliced from the late reply is a success to the SDK, so
    # no retry hides it, and a slow host's timeout is retried as on a real bus
    bus = open_bus(emulator)
    emulator.late_reply(1, bytes([7, 0, 0, 0, 0, 0, 0x10, 0x08, 0, 0]))
    assert bus.hardware_errors([1, 2, 3]) == {}
    emulator.late_reply(2, bytes([1]))  # and a short one before a longer read
    rows = bus.sync_read([ct.PRESENT_CURRENT, ct.PRESENT_POSITION], [1, 2, 3])
    assert [r[ct.PRESENT_POSITION] for r in rows.values()] == [2048, 2048, 2048]
