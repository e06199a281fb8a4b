"""Write the built-in demo frame of `incusreg demo` and its true pose (``incusreg.demo.frame``).

    python -m incusreg.demo_frame --out models/ [--seed 4]

Writes models/phantom_demo_frame.png (or .jpg when the PNG would be large) and models/phantom_demo.json.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from incusreg.demo.frame import write_demo


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m incusreg.demo_frame", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("models"))
    ap.add_argument("--seed", type=int, default=4)
    a = ap.parse_args(argv)
    path = write_demo(a.out, a.seed)
    print(f"wrote {path} ({path.stat().st_size} bytes) and {a.out / 'phantom_demo.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
