"""Train the phantom demo models (``incusreg.demo.phantom``).

    python -m incusreg.phantom --out models/ [--budget-min 3 | --max-steps N] [--seed 0]

Writes models/phantom_coordmap.onnx, models/phantom_locator.onnx and models/phantom_map.json.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from incusreg._cli import DefaultsHelpFormatter, size_wh
from incusreg.demo.phantom import PhantomConfig, train_phantom


def parse_args(argv=None) -> PhantomConfig:
    d = PhantomConfig()
    ap = argparse.ArgumentParser(prog="python -m incusreg.phantom", description=__doc__.splitlines()[0],
                                 formatter_class=DefaultsHelpFormatter)
    ap.add_argument("--out", type=Path, default=d.out, help="output folder")
    ap.add_argument("--budget-min", type=float, default=d.budget_min,
                    help="training time of both networks (data synthesis comes first; 70 %% to the coordinate-map "
                         "network), unless steps are given")
    ap.add_argument("--max-steps", type=int, default=d.max_steps,
                    help="stop each network after this many steps instead (reproducible runs)")
    ap.add_argument("--coordmap-steps", type=int, default=d.coordmap_steps,
                    help="the coordinate-map network's steps (overrides --max-steps)")
    ap.add_argument("--locator-steps", type=int, default=d.locator_steps,
                    help="the locator's steps (overrides --max-steps)")
    ap.add_argument("--networks", type=lambda s: tuple(x for x in s.split(",") if x), default=d.networks,
                    help="which networks to train: coordmap, locator or both (comma-separated)")
    ap.add_argument("--samples", type=int, default=d.samples, help="coordinate-map training crops")
    ap.add_argument("--locator-samples", type=int, default=d.locator_samples, help="locator training frames")
    ap.add_argument("--seed", type=int, default=d.seed, help="seed of the synthesis and the initial weights")
    ap.add_argument("--size", type=int, default=d.size, help="coordinate-map input side S")
    ap.add_argument("--locator-size", type=size_wh, default=d.locator_size, help="locator input W,H")
    ap.add_argument("--max-tilt-deg", type=float, default=d.max_tilt_deg,
                    help="largest out-of-plane angle of a training view from the canonical one")
    ap.add_argument("--max-roll-deg", type=float, default=d.max_roll_deg,
                    help="largest roll about the optical axis of the coordinate-map network's views (180: any)")
    ap.add_argument("--p-mirror", type=float, default=d.p_mirror,
                    help="share of the coordinate-map network's views of the mirrored phantom")
    ap.add_argument("--locator-max-roll-deg", type=float, default=d.locator_max_roll_deg,
                    help="largest roll of the locator's frames")
    ap.add_argument("--batch", type=int, default=d.batch, help="coordinate-map batch size")
    ap.add_argument("--locator-batch", type=int, default=d.locator_batch, help="locator batch size")
    ap.add_argument("--coordmap-init", type=Path, default=d.coordmap_init,
                    help="continue the coordinate-map network from this checkpoint (a previous run's "
                         "checkpoints/phantom_coordmap.pt): a new warm-up and cosine schedule")
    ap.add_argument("--coordmap-lr", type=float, default=d.coordmap_lr,
                    help="the coordinate-map network's peak learning rate")
    ap.add_argument("--threads", type=int, default=d.threads, help="torch CPU threads (0: the idle cores)")
    a = ap.parse_args(argv)
    if not a.networks or set(a.networks) - {"coordmap", "locator"}:
        ap.error(f"--networks {','.join(a.networks)}: expected coordmap, locator or coordmap,locator")
    return PhantomConfig(**vars(a))


def main(argv=None) -> int:
    cfg = parse_args(argv)
    try:
        train_phantom(cfg)
    except ValueError as e:  # bad input (a checkpoint that is not the phantom's network): one line
        print(f"python -m incusreg.phantom: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
