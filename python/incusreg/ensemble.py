"""Join networks trained alike into one ONNX model whose output is the mean of theirs.

    python -m incusreg.ensemble OUT.onnx MODEL.onnx MODEL.onnx [MODEL.onnx...] [--amodal AMODAL.onnx...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from incusreg.export.ensemble import EnsembleError, write_ensemble


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m incusreg.ensemble", description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("models", nargs="+", type=Path)
    ap.add_argument("--amodal", nargs="+", type=Path, default=[],
                    help="models trained with --amodal whose mean fourth channel (the amodal silhouette) the "
                         "ensemble adds to the members' mean visibility, μ and ν")
    a = ap.parse_args(argv)
    try:
        diff = write_ensemble(a.models, a.out, a.amodal)
    except EnsembleError as e:
        print(f"incusreg.ensemble: error: {e}", file=sys.stderr)
        return 2
    size = a.out.stat().st_size / 2**20
    extra = f" + {len(a.amodal)} amodal" if a.amodal else ""
    print(f"{a.out}: {len(a.models)} members{extra}, {size:.1f} MiB, max |ensemble - mean of members| = {diff:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
