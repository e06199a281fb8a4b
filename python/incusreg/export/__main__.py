"""Re-export a training checkpoint to ONNX with the model contract's metadata (and, with
``--prior-cases``, the viewing prior of its training cases).

    python -m incusreg.export CHECKPOINT.pt OUT.onnx [--prior-cases DIR...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from incusreg.data.cases import CaseError, load_case
from incusreg.export.metadata import prior_metadata
from incusreg.export.to_onnx import export_onnx
from incusreg.training.trainer import net_from_checkpoint


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m incusreg.export", description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--prior-cases", nargs="+", type=Path, default=None,
                    help="case folders to (re)compute the viewing prior from: exactly the checkpoint's training cases")
    a = ap.parse_args(argv)
    if not a.checkpoint.is_file():
        print(f"incusreg.export: error: {a.checkpoint}: no such checkpoint", file=sys.stderr)
        return 2
    net, meta = net_from_checkpoint(a.checkpoint)
    md = dict(meta["onnx_metadata"])
    if a.prior_cases:
        try:
            cases = [load_case(d, with_occluders=False) for d in a.prior_cases]
        except CaseError as e:
            print(f"incusreg.export: error: {e}", file=sys.stderr)
            return 2
        trained = sorted(x for x in md.get("incusreg.training_cases", "").split(",") if x)
        if sorted(c.name for c in cases) != trained:
            print(f"incusreg.export: error: --prior-cases {', '.join(c.name for c in cases)} are not the checkpoint's "
                  f"training cases ({', '.join(trained)}): a prior from other cases would leak their poses",
                  file=sys.stderr)
            return 2
        md.update(prior_metadata(cases))
    diff = export_onnx(net, a.out, meta["input_wh"], md)
    print(f"{a.out}: exported, max |torch - onnxruntime| = {diff:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
