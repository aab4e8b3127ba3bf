#!/usr/bin/env python3
"""Sets the decoding a flow checkpoint uses for trusted arrows (`decode_trusted` in its config).

    python3 scripts/set-decode.py CHECKPOINT --trusted local_expected   # or argmax, expected, none

Training chooses one decoding (`decode`) by the overall val ADE with error-free (trusted) arrows.
`decode_trusted` overrides it for trusted arrows only; docs/results.md says how it was chosen, on
the val split. The script rewrites the config tensor (`lilac.config_json`, the config as UTF-8 JSON
bytes) inside the safetensors file and the JSON sidecar beside it; the weights are copied byte for
byte. Plain Python, no dependencies.
"""
import argparse
import json
import pathlib
import struct

CONFIG_TENSOR = "lilac.config_json"
MODES = ["argmax", "expected", "local_expected"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=pathlib.Path)
    ap.add_argument("--trusted", required=True, choices=MODES + ["none"])
    a = ap.parse_args()
    raw = a.checkpoint.read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + n])
    data = raw[8 + n :]
    if CONFIG_TENSOR not in header:
        raise SystemExit(f"{a.checkpoint}: no {CONFIG_TENSOR} tensor (not a LILAC flow checkpoint)")
    meta = header.pop("__metadata__", None)
    # Every tensor's bytes, in file order.
    names = sorted(header, key=lambda k: header[k]["data_offsets"][0])
    blobs = {k: data[header[k]["data_offsets"][0] : header[k]["data_offsets"][1]] for k in names}
    cfg = json.loads(blobs[CONFIG_TENSOR])
    if a.trusted == "none":
        cfg.pop("decode_trusted", None)
    else:
        cfg["decode_trusted"] = a.trusted
    blobs[CONFIG_TENSOR] = json.dumps(cfg, separators=(",", ":")).encode()
    out_header = {}
    if meta is not None:
        out_header["__metadata__"] = meta
    offset = 0
    for k in names:
        entry = dict(header[k])
        if k == CONFIG_TENSOR:
            entry["shape"] = [len(blobs[k])]
        entry["data_offsets"] = [offset, offset + len(blobs[k])]
        offset += len(blobs[k])
        out_header[k] = entry
    head = json.dumps(out_header, separators=(",", ":")).encode()
    head += b" " * (-len(head) % 8)
    body = b"".join(blobs[k] for k in names)
    tmp = a.checkpoint.with_suffix(".safetensors.part")
    tmp.write_bytes(struct.pack("<Q", len(head)) + head + body)
    tmp.replace(a.checkpoint)
    a.checkpoint.with_suffix(".json").write_text(json.dumps(cfg, indent=2))
    print(f"{a.checkpoint}: decode {cfg.get('decode')}, decode_trusted {cfg.get('decode_trusted')}")


if __name__ == "__main__":
    main()
