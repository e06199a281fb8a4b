"""Train the phantom demo models (``incusreg.demo.phantom``).

    python -m incusreg.phantom --out models/ [--budget-min 3] [--seed 0]

Writes models/phantom_coordmap.onnx, models/phantom_locator.onnx and models/phantom_map.json.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from incusreg._cli import size_wh
from incusreg.demo.phantom import PhantomConfig, train_phantom


def main(argv=None) -> int:
    d = PhantomConfig()
    ap = argparse.ArgumentParser(prog="python -m incusreg.phantom", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=d.out)
    ap.add_argument("--budget-min", type=float, default=d.budget_min,
                    help="training time of both networks (data synthesis comes first)")
    ap.add_argument("--max-steps", type=int, default=d.max_steps,
                    help="stop each network after this many steps instead (reproducible runs)")
    ap.add_argument("--samples", type=int, default=d.samples)
    ap.add_argument("--locator-samples", type=int, default=d.locator_samples)
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--size", type=int, default=d.size)
    ap.add_argument("--locator-size", type=size_wh, default=d.locator_size)
    ap.add_argument("--max-tilt-deg", type=float, default=d.max_tilt_deg)
    ap.add_argument("--max-roll-deg", type=float, default=d.max_roll_deg)
    ap.add_argument("--threads", type=int, default=d.threads, help="torch CPU threads (0: the idle cores)")
    train_phantom(PhantomConfig(**vars(ap.parse_args(argv))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
