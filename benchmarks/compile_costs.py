"""What compiling cost, read from a JAX persistent compilation cache.

    python benchmarks/compile_costs.py [CACHE_DIR] [--top 15]

The test suite keeps every program it compiles in one cache (tests/conftest.py:
``$TMPDIR/reload-test-jax-cache``, the default here); a cold run of the suite
fills it. JAX stores each program's compile time in whole
seconds (rounded down) at the head of its entry, so the sums below are lower
bounds. Prints the total, how the programs spread by compile time, and the
jitted functions whose programs cost most, with how many distinct programs
(shapes, configs, policies) each compiled to: a function with many programs
is one where tests that share shapes would share compilations.

Written here because JAX has no public reader of its cache's entries; the entry
format is ``jax._src.compilation_cache.extract_executable_and_time``'s (a private
module: the jax of constraints.txt), after the zlib or zstandard compression JAX
applies.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import tempfile
import zlib
from pathlib import Path

from jax._src.compilation_cache import extract_executable_and_time

DEFAULT = Path(os.environ.get("TMPDIR", tempfile.gettempdir())) / "reload-test-jax-cache"


def _decompress(blob: bytes) -> bytes:
    try:
        return zlib.decompress(blob)
    except zlib.error:
        import zstandard  # JAX compresses with it when it is installed

        return zstandard.ZstdDecompressor().decompress(blob)


def entries(cache: Path) -> list[tuple[str, int]]:
    """(jitted function's name, compile seconds) of every entry in ``cache``."""
    out = []
    for f in sorted(cache.glob("*-cache")):
        _, secs = extract_executable_and_time(_decompress(f.read_bytes()))
        out.append((re.sub(r"-[0-9a-f]{32,}-cache$", "", f.name), secs))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("cache", nargs="?", type=Path, default=DEFAULT)
    ap.add_argument("--top", type=int, default=15)
    args = ap.parse_args()
    if not args.cache.is_dir():
        raise SystemExit(f"error: {args.cache}: no such cache directory")
    rows = entries(args.cache)
    total = sum(s for _, s in rows)
    print(f"{args.cache}: {len(rows)} programs, at least {total} s of compiling")
    for span, lo, hi in (("under 1 s", 0, 1), ("1 to 4 s", 1, 5), ("5 s or more", 5, None)):
        part = [s for _, s in rows if lo <= s and (hi is None or s < hi)]
        print(f"  programs of {span:<11}: {len(part):4d}, {sum(part):5d} s")
    by_name, count = collections.Counter(), collections.Counter()
    for name, s in rows:
        by_name[name] += s
        count[name] += 1
    print(f"  {'seconds':>7}  {'programs':>8}  jitted function")
    for name, s in by_name.most_common(args.top):
        print(f"  {s:7d}  {count[name]:8d}  {name}")


if __name__ == "__main__":
    main()
