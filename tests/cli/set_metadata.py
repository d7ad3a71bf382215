#!/usr/bin/env python3
"""Writes a copy of a sac checkpoint with one metadata entry removed (no VALUE: the "env" entry
that `sac train` adds, as the library's save_checkpoint writes it) or set to VALUE (any text, JSON-
escaped: a crafted file's). The checksum covers the tensors, not the header.
Usage: set_metadata.py CHECKPOINT OUT KEY [VALUE]"""
import json
import struct
import sys

with open(sys.argv[1], "rb") as f:
    data = f.read()
(n,) = struct.unpack("<Q", data[:8])
header = json.loads(data[8:8 + n])
if len(sys.argv) > 4:
    header["__metadata__"][sys.argv[3]] = sys.argv[4]
else:
    del header["__metadata__"][sys.argv[3]]
text = json.dumps(header, separators=(",", ":")).encode()
with open(sys.argv[2], "wb") as f:
    f.write(struct.pack("<Q", len(text)) + text + data[8 + n:])
