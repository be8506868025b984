"""The APT driver speaks the Thorlabs protocol byte for byte, checked against a fake controller."""

import struct

import pytest

from hardware.base import DeviceLostError, DeviceTimeoutError, HardwareError, SoftLimitError
from hardware.drivers.apt_stage import COUNTS_PER_MM, AptStage, header, move_absolute

from .fakes import FakeAptController

CPM = 34554.96


def new_stage(steps=3, start_mm=5.0):
    fake = FakeAptController(position_counts=round(start_mm * CPM), steps_per_move=steps)
    return AptStage(fake, "relay", (0.0, 25.0), CPM, poll_interval_s=0.0), fake


def test_z8_actuators_have_34554_96_counts_per_mm():
    assert COUNTS_PER_MM["Z825B"] == COUNTS_PER_MM["MTS50-Z8"] == CPM


def test_opening_enables_the_channel():
    _, fake = new_stage()
    assert fake.written == [bytes.fromhex("100201015001")]
    assert fake.enabled


def test_move_absolute_bytes():
    stage, fake = new_stage()
    stage.move_to(10.0)  # 345549.6 counts -> 345550 = 0x000545CE
    assert fake.written[-1] == bytes.fromhex("530406 00 d0 01 0100 ce450500".replace(" ", ""))
    assert move_absolute(-1) == bytes.fromhex("53040600d0010100ffffffff")


def test_move_relative_bytes():
    stage, fake = new_stage()
    stage.move_by(-2.5)  # -86387.4 counts -> -86387 = 0xFFFEAE8D
    assert fake.written[-2] == bytes.fromhex("900401005001")  # the position it starts from
    assert fake.written[-1] == bytes.fromhex("48040600d00101008daefeff")


def test_home_stop_and_status_request_bytes():
    stage, fake = new_stage()
    stage.home()
    stage.stop()
    assert stage.position_mm == pytest.approx(5.0, abs=1 / CPM)
    assert fake.written[1:] == [
        bytes.fromhex("430401005001"),  # MOVE_HOME, channel 1
        bytes.fromhex("650401025001"),  # MOVE_STOP, channel 1, profiled stop
        bytes.fromhex("900401005001"),  # REQ_DCSTATUSUPDATE, channel 1
    ]
    assert header(0x0429, 1) == bytes.fromhex("290401005001")  # REQ_STATUSBITS


def test_position_and_moving_from_dc_status_updates():
    stage, fake = new_stage(steps=4)
    stage.move_to(12.0)
    assert stage.is_moving
    assert 5.0 < stage.position_mm < 12.0
    stage.wait(5.0)
    assert stage.position_mm == pytest.approx(12.0, abs=0.5 / CPM)
    assert not stage.is_moving
    assert stage.status_bits() & 0x80000000  # channel enabled


def test_unsolicited_move_completed_is_skipped():
    stage, fake = new_stage(steps=1)
    stage.move_to(7.0)
    stage.wait(5.0)  # the completion message arrives ahead of a status reply
    assert stage.position_mm == pytest.approx(7.0, abs=0.5 / CPM)


def test_wait_times_out_while_moving():
    stage, fake = new_stage(steps=10**6)
    stage.move_to(20.0)
    with pytest.raises(DeviceTimeoutError, match="still moving"):
        stage.wait(0.05)


def test_silent_controller_is_a_lost_device():
    stage, fake = new_stage()
    fake.unplugged = True
    with pytest.raises(DeviceLostError):
        stage.move_to(6.0)
    fake.unplugged = False
    fake.read = lambda size: b""  # answers nothing
    with pytest.raises(DeviceLostError, match="stopped answering"):
        _ = stage.position_mm


def test_controller_faults_are_reported_with_their_text():
    stage, fake = new_stage()
    notes = b"Motor overcurrent".ljust(64, b"\0")
    fake._reply(0x0081, struct.pack("<HH", 0x0453, 25) + notes)  # HW_RICHRESPONSE
    with pytest.raises(HardwareError, match=r"fault: code 25 \(Motor overcurrent\)"):
        _ = stage.position_mm


STATUS_REQUEST = bytes.fromhex("900401005001")  # REQ_DCSTATUSUPDATE, channel 1
SERVER_ALIVE = bytes.fromhex("920400005001")  # ACK_DCSTATUSUPDATE


def test_wait_acknowledges_each_status_and_returns_on_move_completed():
    stage, fake = new_stage(steps=4)
    stage.move_to(7.0)
    sent = len(fake.written)
    stage.wait(5.0)
    # poll, ack, poll, ack: the last ack's step ends the move and MOVE_COMPLETED (0x0464)
    # arrives unsolicited; wait returns on it without polling again
    assert fake.written[sent:] == [STATUS_REQUEST, SERVER_ALIVE] * 2
    assert fake.read(1) == b""  # nothing left unread
    assert stage.position_mm == pytest.approx(7.0, abs=0.5 / CPM)


def test_wait_returns_on_move_homed():
    stage, fake = new_stage(steps=2)
    stage.home()
    assert fake.written[-1] == bytes.fromhex("430401005001")
    stage.wait(5.0)
    assert fake.written[-2:] == [STATUS_REQUEST, SERVER_ALIVE]  # then MOVE_HOMED 44 04 01 00
    assert stage.position_mm == 0.0


def test_wait_returns_on_move_stopped():
    stage, fake = new_stage(steps=10**6)
    stage.move_to(20.0)
    stage.stop()  # the controller answers MOVE_STOPPED (0x0466) with its status
    sent = len(fake.written)
    stage.wait(5.0)
    assert fake.written[sent:] == []
    assert 5.0 <= stage.position_mm < 20.0 and not stage.is_moving


def test_completion_of_an_earlier_move_does_not_end_the_next_wait():
    stage, fake = new_stage(steps=1)
    stage.move_to(7.0)
    _ = stage.position_mm  # the move ends here: MOVE_COMPLETED comes ahead of the status reply
    stage.move_to(9.0)
    stage.wait(5.0)
    assert stage.position_mm == pytest.approx(9.0, abs=0.5 / CPM)


def test_move_completed_on_a_limit_switch_is_a_limit_error():
    stage, fake = new_stage(steps=2)
    stage.move_to(24.0)
    fake.switches = 0x01  # the forward limit switch trips: MOVE_COMPLETED carries its bit
    with pytest.raises(SoftLimitError, match="hardware limit switch"):
        stage.wait(5.0)
    assert fake.written[-1] == SERVER_ALIVE  # raised on the completion, not on a later poll


def test_without_completion_messages_wait_ends_on_the_status_bits():
    stage, fake = new_stage(steps=3)
    fake.sends_completions = False
    stage.move_to(8.0)
    sent = len(fake.written)
    stage.wait(5.0)
    # poll (3 -> 2 steps), ack (-> 1), poll (-> 0: at rest, no MOVE_COMPLETED): done
    assert fake.written[sent:] == [STATUS_REQUEST, SERVER_ALIVE, STATUS_REQUEST]
    assert stage.position_mm == pytest.approx(8.0, abs=0.5 / CPM)
