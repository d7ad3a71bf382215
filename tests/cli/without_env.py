#!/usr/bin/env python3
"""Writes a copy of a sac checkpoint without the "env" entry that `sac train` adds to its metadata,
as the library's save_checkpoint writes it (the checksum covers the tensors, not the header).
Usage: without_env.py CHECKPOINT OUT"""
import json
import struct
import sys

with open(sys.argv[1], "rb") as f:
    data = f.read()
(n,) = struct.unpack("<Q", data[:8])
header = json.loads(data[8:8 + n])
del header["__metadata__"]["env"]
text = json.dumps(header, separators=(",", ":")).encode()
with open(sys.argv[2], "wb") as f:
    f.write(struct.pack("<Q", len(text)) + text + data[8 + n:])
