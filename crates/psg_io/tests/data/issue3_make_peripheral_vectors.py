"""Writes the golden load-cell and mocap packets of issue 3 with Python's
`struct`, straight from the vendor layouts (ATI RDT manual 9620-05; the
NatNet 4.1 SDK's NatNetClient.py unpacker; ATI Net F/T CAN §15), so that the
Rust codecs are checked against an implementation that shares no code with
them. Run from this folder: `python issue3_make_peripheral_vectors.py`.
"""
import struct

# --- ATI RDT (big-endian) ---------------------------------------------------
with open("issue3_rdt_request_realtime.bin", "wb") as f:
    f.write(struct.pack(">HHI", 0x1234, 0x0002, 0))
with open("issue3_rdt_request_bias.bin", "wb") as f:
    f.write(struct.pack(">HHI", 0x1234, 0x0042, 0))
with open("issue3_rdt_request_buffered_100.bin", "wb") as f:
    f.write(struct.pack(">HHI", 0x1234, 0x0003, 100))

RECORD = ">III6i"
with open("issue3_rdt_record.bin", "wb") as f:
    # seq 7, ft_seq 123456, overload (bit 30); 1.5 N, -2.25 N, 900 N, 1 mN·m, -20 N·m, 0 at cpf = cpt = 1e6
    f.write(struct.pack(RECORD, 7, 123456, 1 << 30, 1_500_000, -2_250_000, 900_000_000, 1_000, -20_000_000, 0))
with open("issue3_rdt_buffered_3.bin", "wb") as f:
    for k in range(3):
        f.write(struct.pack(RECORD, 1 + k, 1000 + 79 * k, 0, k, -k, 2 * k, 3 * k, -4 * k, 5 * k))

# --- NatNet 4.1 (little-endian) ---------------------------------------------
def message(msg_id, payload):
    return struct.pack("<HH", msg_id, len(payload)) + payload

def cstr(s):
    return s.encode() + b"\0"

info = b"psg firmware_sim (Motive emulator)".ljust(256, b"\0")
info += bytes([3, 1, 0, 0]) + bytes([4, 1, 0, 0])
info += struct.pack("<QHB4s", 1_000_000, 0, 0, b"\0\0\0\0")  # sSender_Server tail
with open("issue3_natnet_serverinfo.bin", "wb") as f:
    f.write(message(1, info))

body = cstr("finger1") + struct.pack("<I", 2) + cstr("finger1_1") + cstr("finger1_2")
modeldef = struct.pack("<I", 1) + struct.pack("<II", 0, len(body)) + body
with open("issue3_natnet_modeldef.bin", "wb") as f:
    f.write(message(5, modeldef))

def sized_list(items):
    data = b"".join(items)
    return struct.pack("<II", len(items), len(data)) + data

frame = struct.pack("<I", 1234)  # frame number
frame += sized_list([cstr("finger1") + struct.pack("<I", 2) + struct.pack("<6f", 0.01, 0.02, 0.03, 0, 0, 0)])
frame += sized_list([])  # legacy unlabeled markers
frame += sized_list([struct.pack("<i3f4ffh", 9, 0.1, 0.2, 0.3, 0, 0, 0, 1, 0.0005, 1)])  # one rigid body
frame += sized_list([])  # skeletons
frame += sized_list([])  # assets
frame += sized_list([
    struct.pack("<I3ffhf", (1 << 16) | 1, 0.01, 0.02, 0.03, 0.004, 0x08 | 0x02, 0.0002),
    struct.pack("<I3ffhf", (1 << 16) | 2, 0.0, 0.0, 0.0, 0.004, 0x08 | 0x01, 0.0),  # occluded
])
frame += sized_list([])  # force plates
frame += sized_list([])  # devices
# timecode, sub, timestamp, mid-exposure, received, transmit, precision s, frac, params
frame += struct.pack("<IIdqqqIIh", 0, 0, 10.25, 10_250_000, 10_252_000, 10_253_000, 0, 0, 0)
with open("issue3_natnet_frame_v41.bin", "wb") as f:
    f.write(message(7, frame))

# --- Net F/T CAN short answer (little-endian i16) ---------------------------
# Base 0x100: Fx=100 Fy=-200 Fz=3200 Tx=-4 Ty=5 Tz=-6000, status 0x4000, sample 65535
with open("issue3_netft_can_short.txt", "w") as f:
    f.write("# id_hex data_hex (base 0x100; Fx Tx Fy Ty | Fz Tz status sample#)\n")
    f.write("105 " + struct.pack("<4h", 100, -4, -200, 5).hex().upper() + "\n")
    f.write("106 " + struct.pack("<hhHH", 3200, -6000, 0x4000, 65535).hex().upper() + "\n")
