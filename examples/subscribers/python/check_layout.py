#!/usr/bin/env python3
"""Checks the ctypes mirror of the telemetry sample (lathe_telemetry.py) against the Rust layout.

The Rust side prints its layout as JSON (`cargo run -p lathe-telemetry --example sample_layout`,
or the app's tests/subscribers.rs): every field's offset, size and type, the sizes and
alignments, the iceoryx2 type name, and, when the test adds it, what iceoryx2 recorded for the
payload in a service the Rust side created. This script compares each with the ctypes structure
and prints every difference; exit code 0 when there is none.

    python3 check_layout.py --layout layout.json [--open-service NAME]

`--open-service NAME` also opens that (Rust-created) service with the ctypes type, so iceoryx2
itself confirms the type name, size and alignment match.
"""

import argparse
import ctypes
import json
import re
import sys

from lathe_telemetry import (
    TELEMETRY_SAMPLE_VERSION,
    TELEMETRY_TYPE_NAME,
    AxisTelemetry,
    TelemetrySample,
)

_SCALARS = {
    (ctypes.c_uint64, 8): "u64",
    (ctypes.c_uint32, 4): "u32",
    (ctypes.c_double, 8): "f64",
    (ctypes.c_float, 4): "f32",
    (ctypes.c_int64, 8): "i64",
    (ctypes.c_int32, 4): "i32",
}


def rust_type(t):
    """The Rust spelling of a ctypes type (`u64`, `[f64; 12]`, `[AxisTelemetry; 2]`)."""
    if isinstance(t, type) and issubclass(t, ctypes.Array):
        return f"[{rust_type(t._type_)}; {t._length_}]"
    if isinstance(t, type) and issubclass(t, ctypes.Structure):
        return t.__name__
    for (ct, size), name in _SCALARS.items():
        if t is ct and ctypes.sizeof(t) == size:
            return name
    return f"<ctypes {t.__name__}>"


def compare_struct(py, rust, problems):
    """Appends every difference between a ctypes structure and a Rust StructLayout."""
    name = rust["name"]
    if py.__name__ != name:
        problems.append(f"structure name: ctypes {py.__name__}, Rust {name}")
    if ctypes.sizeof(py) != rust["size"]:
        problems.append(f"{name}: size ctypes {ctypes.sizeof(py)}, Rust {rust['size']}")
    if ctypes.alignment(py) != rust["alignment"]:
        problems.append(f"{name}: alignment ctypes {ctypes.alignment(py)}, Rust {rust['alignment']}")
    py_fields = [(f[0], f[1]) for f in py._fields_]
    py_names = [n for n, _ in py_fields]
    rust_names = [f["name"] for f in rust["fields"]]
    if py_names != rust_names:
        problems.append(f"{name}: fields ctypes {py_names}, Rust {rust_names}")
    by_name = dict(py_fields)
    for f in rust["fields"]:
        if f["name"] not in by_name:
            continue
        t = by_name[f["name"]]
        desc = getattr(py, f["name"])
        what = f"{name}.{f['name']}"
        if desc.offset != f["offset"]:
            problems.append(f"{what}: offset ctypes {desc.offset}, Rust {f['offset']}")
        if desc.size != f["size"]:
            problems.append(f"{what}: size ctypes {desc.size}, Rust {f['size']}")
        if rust_type(t) != f["rust_type"]:
            problems.append(f"{what}: type ctypes {rust_type(t)}, Rust {f['rust_type']}")


def recorded_details(detail):
    """(type name, size, alignment) from iceoryx2's TypeDetail (its Debug text: the Python
    binding has no getters)."""
    text = str(detail)
    m = re.search(r'type_name: StaticString<\d+> \{ len: \d+, data: "(.*)" \}, size: (\d+), alignment: (\d+)', text)
    if not m:
        raise ValueError(f"cannot read iceoryx2's TypeDetail: {text}")
    return m.group(1), int(m.group(2)), int(m.group(3))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--layout", required=True, help="the Rust layout, JSON")
    p.add_argument("--open-service", help="open this Rust-created service with the ctypes type")
    args = p.parse_args()
    with open(args.layout, encoding="utf-8") as f:
        rust = json.load(f)
    problems = []
    if rust["version"] != TELEMETRY_SAMPLE_VERSION:
        problems.append(f"layout version: Python {TELEMETRY_SAMPLE_VERSION}, Rust {rust['version']}")
    if rust["iceoryx2_type_name"] != TELEMETRY_TYPE_NAME:
        problems.append(f"type name: Python {TELEMETRY_TYPE_NAME!r}, Rust {rust['iceoryx2_type_name']!r}")
    compare_struct(TelemetrySample, rust["sample"], problems)
    compare_struct(AxisTelemetry, rust["axis"], problems)

    import iceoryx2 as iox2

    # What iceoryx2's Python binding sends for the ctypes type.
    py_detail = (iox2.get_type_name(TelemetrySample), ctypes.sizeof(TelemetrySample), ctypes.alignment(TelemetrySample))
    recorded = rust.get("iceoryx2_recorded")
    if recorded is not None:
        want = (recorded["payload"]["type_name"], recorded["payload"]["size"], recorded["payload"]["alignment"])
        if py_detail != want:
            problems.append(f"iceoryx2 payload type: Python sends {py_detail}, the Rust service recorded {want}")
    node = iox2.NodeBuilder.new().config(iox2.config.default()).create(iox2.ServiceType.Ipc)
    if args.open_service:
        try:
            service = node.service_builder(iox2.ServiceName.new(args.open_service)).publish_subscribe(TelemetrySample).open()
        except iox2.PublishSubscribeOpenError as e:
            problems.append(f"iceoryx2 refused to open {args.open_service!r} with the ctypes type: {e}")
        else:
            got = recorded_details(service.static_config.message_type_details.payload)
            if got != py_detail:
                problems.append(f"the opened service's payload {got} is not the ctypes type's {py_detail}")
            user = recorded_details(service.static_config.message_type_details.user_header)
            if recorded is not None:
                rh = recorded["user_header"]
                if user != (rh["type_name"], rh["size"], rh["alignment"]):
                    problems.append(f"user header: Python {user}, Rust {rh}")

    for line in problems:
        print(f"MISMATCH {line}")
    if problems:
        print(f"{len(problems)} layout mismatches", file=sys.stderr)
        return 1
    n = len(rust["sample"]["fields"]) + len(rust["axis"]["fields"])
    print(
        f"layout OK: {n} fields, TelemetrySample {ctypes.sizeof(TelemetrySample)} B align "
        f"{ctypes.alignment(TelemetrySample)}, iceoryx2 type name {py_detail[0]!r}"
        + (f", service {args.open_service!r} opened" if args.open_service else "")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
