#!/usr/bin/env python3
"""Writes a safetensors checkpoint's byte planes under a content-hash name, for the web build.

The same reordering as core/src/byte_planes.rs (`split_safetensors`): the header (8 bytes of
length, then JSON) unchanged, then byte 0 of every element of the tensor data, byte 1, and so
on. The app joins it back (`join_safetensors`); a test (app/src/catalog.rs) checks this script
against it. The file is named STEM.HASH.planes, HASH the first 16 hex digits of its SHA-256, so a
changed checkpoint gets a new name (cache-busting) and an unchanged one keeps its name.

Usage: scripts/byte-planes.py CHECKPOINT --planes N --out-dir DIR
Prints the written file's name.
"""

import argparse
import hashlib
import os
import struct
import sys


def split_safetensors(data: bytes, planes: int) -> bytes:
    offset = 0
    if len(data) >= 8:
        offset = struct.unpack("<Q", data[:8])[0] + 8
        if offset > len(data):
            offset = 0
    body = data[offset:]
    planes = max(planes, 1)
    return data[:offset] + b"".join(body[p::planes] for p in range(planes))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--planes", type=int, required=True)
    ap.add_argument("--out-dir", required=True)
    a = ap.parse_args()
    try:
        data = open(a.checkpoint, "rb").read()
    except OSError as e:
        sys.exit(f"cannot read {a.checkpoint}: {e}")
    planar = split_safetensors(data, a.planes)
    stem = os.path.basename(a.checkpoint).removesuffix(".safetensors")
    name = f"{stem}.{hashlib.sha256(planar).hexdigest()[:16]}.planes"
    os.makedirs(a.out_dir, exist_ok=True)
    tmp = os.path.join(a.out_dir, name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(planar)
    os.replace(tmp, os.path.join(a.out_dir, name))
    print(name)


if __name__ == "__main__":
    main()
