#!/usr/bin/env python3
"""Reads a sac checkpoint with nothing but Python's standard library, the way NumPy's or
PyTorch's safetensors loaders do: 8-byte little-endian header length, JSON header, raw
little-endian tensors at the given offsets. Checks the policy's first layer against its shape.
Usage: read_checkpoint.py CHECKPOINT"""
import json
import struct
import sys

path = sys.argv[1]
with open(path, "rb") as f:
    data = f.read()
(n,) = struct.unpack("<Q", data[:8])
header = json.loads(data[8:8 + n])
meta = header.pop("__metadata__")
assert meta["format"] == "sac.checkpoint", meta
body = data[8 + n:]
sizes = {"F32": 4, "F64": 8, "I64": 8, "U64": 8, "U8": 1}
for name, t in header.items():
    begin, end = t["data_offsets"]
    count = 1
    for d in t["shape"]:
        count *= d
    assert end - begin == count * sizes[t["dtype"]], name
    assert end <= len(body), name
w = header["policy.l0.weight"]
out_features, in_features = w["shape"]
assert in_features == int(meta["state_size"]), (w, meta)
begin, end = w["data_offsets"]
values = struct.unpack("<%df" % (out_features * in_features), body[begin:end])
bound = 1.0 / in_features ** 0.5 + 1.0  # trained a little from U(-1/sqrt(in), 1/sqrt(in))
assert all(abs(v) < bound for v in values)
print("read %d tensors; policy.l0.weight is [%d, %d]; env %s" % (len(header), out_features, in_features, meta.get("env")))
