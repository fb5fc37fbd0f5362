"""The official ROBOTIS Python SDK (`dynamixel-sdk` from PyPI) against `thirdarm sim`'s pty.

    python sdk_check.py PORT BAUD

Pings and reads the model number of servos 1-4, switches torque on, sync-writes four goal
positions and sync-reads the present positions until the servos are there, reads the state
block (Present Current to Present Temperature) of all four with a fast sync read and with a
sync read, bulk-reads a different register of each servo, tries an EEPROM write with torque on (it must be refused),
and reboots servo 1 (its torque goes off). Prints what it read as one JSON object, for
tests/client_sdk.rs to compare with the simulator's state; exits non-zero on a failed
transaction.
"""

import json
import sys
import time

from dynamixel_sdk import (COMM_RX_TIMEOUT, COMM_SUCCESS, GroupBulkRead, GroupSyncRead,
                           GroupSyncWrite, PacketHandler, PortHandler)

# MX-64(2.0) control table (docs/reference.md, *MX-64(2.0) control table*).
MODEL_NUMBER, ID, TORQUE_ENABLE, HARDWARE_ERROR = 0, 7, 64, 70
GOAL_POSITION, PRESENT_POSITION, PRESENT_TEMPERATURE = 116, 132, 146
# The daemon's state block: Present Current (126) to Present Temperature (146), 21 bytes.
STATE_ADDRESS, STATE_BYTES = 126, 21
IDS = [1, 2, 3, 4]
GOALS = {1: 2148, 2: 1948, 3: 2348, 4: 2048 + 400}


def check(what, comm, error, ph):
    if comm != COMM_SUCCESS:
        sys.exit(f"{what}: {ph.getTxRxResult(comm)}")
    if error:
        sys.exit(f"{what}: {ph.getRxPacketError(error)}")


def le32(v):
    return [v & 0xFF, (v >> 8) & 0xFF, (v >> 16) & 0xFF, (v >> 24) & 0xFF]


def main():
    port_name, baud = sys.argv[1], int(sys.argv[2])
    port = PortHandler(port_name)
    ph = PacketHandler(2.0)
    if not port.openPort() or not port.setBaudRate(baud):
        sys.exit(f"cannot open {port_name} at {baud}")
    out = {"ping": {}, "model": {}}
    for i in IDS:
        model, comm, err = ph.ping(port, i)
        check(f"ping {i}", comm, err, ph)
        out["ping"][i] = model
        value, comm, err = ph.read2ByteTxRx(port, i, MODEL_NUMBER)
        check(f"model number {i}", comm, err, ph)
        out["model"][i] = value
    for i in IDS:
        check(f"torque on {i}", *ph.write1ByteTxRx(port, i, TORQUE_ENABLE, 1), ph)

    sync_write = GroupSyncWrite(port, ph, GOAL_POSITION, 4)
    for i in IDS:
        sync_write.addParam(i, le32(GOALS[i]))
    comm = sync_write.txPacket()
    check("sync write", comm, 0, ph)
    out["goals"] = GOALS

    sync_read = GroupSyncRead(port, ph, PRESENT_POSITION, 4)
    for i in IDS:
        sync_read.addParam(i)
    deadline = time.monotonic() + 5.0
    out["late_replies"] = 0
    while True:
        comm = sync_read.txRxPacket()
        # This read polls until the servos are there: a reply later than the SDK's short
        # timeout (the simulator's thread held up on a shared machine) is dropped with what
        # else came, asked again and counted; no reply for the whole 5 s fails.
        if comm == COMM_RX_TIMEOUT and time.monotonic() < deadline:
            out["late_replies"] += 1
            time.sleep(0.05)
            port.clearPort()
            continue
        check("sync read", comm, 0, ph)
        present = {}
        for i in IDS:
            if not sync_read.isAvailable(i, PRESENT_POSITION, 4):
                sys.exit(f"sync read: no present position of {i}")
            present[i] = sync_read.getData(i, PRESENT_POSITION, 4)
        # Exactly there: the test compares these with the simulator's registers afterwards.
        if all(present[i] == GOALS[i] for i in IDS) or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    out["sync_read"] = present

    # The state block, by fast sync read (one combined reply) and by sync read.
    for name, read in [("fast_sync_read", "fastSyncRead"), ("state_sync_read", "txRxPacket")]:
        group = GroupSyncRead(port, ph, STATE_ADDRESS, STATE_BYTES)
        for i in IDS:
            group.addParam(i)
        check(name, getattr(group, read)(), 0, ph)
        out[name] = {i: bytes(group.data_dict[i]).hex() for i in IDS}

    bulk = GroupBulkRead(port, ph)
    wanted = {1: (PRESENT_POSITION, 4), 2: (PRESENT_TEMPERATURE, 1), 3: (MODEL_NUMBER, 2),
              4: (HARDWARE_ERROR, 1)}
    for i, (addr, n) in wanted.items():
        bulk.addParam(i, addr, n)
    check("bulk read", bulk.txRxPacket(), 0, ph)
    out["bulk_read"] = {}
    for i, (addr, n) in wanted.items():
        if not bulk.isAvailable(i, addr, n):
            sys.exit(f"bulk read: nothing from {i}")
        out["bulk_read"][i] = {"addr": addr, "len": n, "value": bulk.getData(i, addr, n)}

    # EEPROM (the ID) with torque on: the servo answers with an access error and keeps its ID.
    comm, err = ph.write1ByteTxRx(port, 1, ID, 9)
    out["eeprom_with_torque"] = {"comm": comm, "error": err,
                                 "error_text": ph.getRxPacketError(err) if err else ""}

    check("reboot 1", *ph.reboot(port, 1), ph)
    deadline = time.monotonic() + 3.0
    while True:
        torque, comm, err = ph.read1ByteTxRx(port, 1, TORQUE_ENABLE)
        if comm == COMM_SUCCESS or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    check("torque after reboot", comm, err, ph)
    out["torque_after_reboot"] = torque
    port.closePort()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
