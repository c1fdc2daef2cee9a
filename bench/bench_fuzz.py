"""The fuzzer's longer run (issue 9): prints measured figures, asserts nothing.

    python bench/bench_fuzz.py [--messages 500000] [--signed]

The same as tests/test_fuzz.py (a seeded fuzzer against the SITL during a real-time OFFBOARD
flight of `paper`, every datagram with the counter it must land in), with more messages: the
counters the SITL reports against the fuzzer's, and the flight's max |e| after 10 s.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--messages", type=int, default=500_000)
    ap.add_argument("--signed", action="store_true")
    ap.add_argument("--seed", type=int, default=21)
    a = ap.parse_args()
    from fuzz import Fuzzer
    from test_fuzz import COUNTED, fly_under_fuzz

    tmp = Path(tempfile.mkdtemp(prefix="gvac_fuzz_"))
    if a.signed:
        key = tmp / "key"
        key.write_text(bytes(range(32)).hex())
        f = Fuzzer(a.seed, key=bytes(range(32)), wrong_key=bytes(range(1, 33)))
        stats, met = fly_under_fuzz(tmp, f, a.messages, "--signing-key", str(key), key=key,
                                    spread_s=max(20.0, a.messages / 5000.0))
    else:
        f = Fuzzer(a.seed)
        stats, met = fly_under_fuzz(tmp, f, a.messages, spread_s=max(20.0, a.messages / 5000.0))
    c = stats["counters"]
    print(f"{f.messages} messages ({'signed' if a.signed else 'unsigned'} vehicle), seed {a.seed}")
    for k in COUNTED:
        print(f"  {k:16s} fuzzer {f.expected.get(k, 0):8d}   SITL {c[k]:8d}")
    errs = {k: v["max_abs_after_settle"] for k, v in met["channels"].items()}
    print(f"flight max |e| after 10 s: {errs}; late or missing setpoints {stats['late_or_missing_setpoints']}")


if __name__ == "__main__":
    main()
