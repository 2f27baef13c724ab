#!/usr/bin/env python3
"""Decodes CAN frames with cantools against docs/infeat.dbc.

Reads one JSON object per line on stdin, {"id": 256, "data": "0011..."},
and prints one per line on stdout, {"id": 256, "name": "STATE_POSE",
"signals": {"x": 1.23, ...}}: the independent decoder the test suite
compares the Rust encoder with.
"""
import json
import sys

import cantools


def main() -> int:
    db = cantools.database.load_file(sys.argv[1])
    for line in sys.stdin:
        if not line.strip():
            continue
        frame = json.loads(line)
        msg = db.get_message_by_frame_id(frame["id"])
        values = msg.decode(bytes.fromhex(frame["data"]), decode_choices=False, scaling=True)
        print(json.dumps({"id": frame["id"], "name": msg.name, "length": msg.length,
                          "signals": {k: float(v) for k, v in values.items()}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
