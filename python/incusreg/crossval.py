"""Leave-one-case-out cross-validation: train without each case, evaluate on it with `incusreg eval`.

    python -m incusreg.crossval --cases DIR DIR DIR --out runs/crossval [--budget-min 6] [--views 30]
        [--hint hand-mask|locate] [--refine off|fast|thorough] [--tta] [--results docs/results.md] [-- TRAIN OPTIONS...]

For each case C: `python -m incusreg.train --cases <the others> --out OUT/holdout_C` (synthesis from the
other cases only), then the Rust pipeline `incusreg eval C --model ... --map ... --views N` on C's real
frame and N exact re-views of it. The per-fold reports are kept in OUT; the table is printed and, with
`--results`, written as Markdown with the command and the date.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

from incusreg._cli import DefaultsHelpFormatter

REPO = Path(__file__).resolve().parents[2]

COLUMNS = [
    ("rotation (°)", "rotation_deg", 1),
    ("x (mm)", "x_mm", 2),
    ("y (mm)", "y_mm", 2),
    ("depth (%)", "z_percent", 1),
    ("ADD (mm)", "add_mm", 2),
    ("mask IoU", "mask_iou", 2),
    ("\\|Δμ\\|", "mean_abs_dmu", 3),
    ("\\|Δν\\|", "mean_abs_dnu", 3),
]


def find_binary() -> Path:
    path = Path(os.environ.get("INCUSREG_BIN", REPO / "target" / "release" / "incusreg"))
    if not path.exists():
        raise SystemExit(f"incusreg.crossval: {path} does not exist: run `make setup` first")
    return path


def run(cmd: list, log) -> None:
    print("$", shlex.join(map(str, cmd)), file=log, flush=True)
    proc = subprocess.run([str(c) for c in cmd], stdout=log, stderr=subprocess.STDOUT)
    if proc.returncode != 0:
        raise SystemExit(f"incusreg.crossval: `{shlex.join(map(str, cmd))}` failed (exit {proc.returncode}); "
                         f"see {log.name}")


def fold(case: Path, others: list[Path], out: Path, args, train_extra: list[str], binary: Path) -> dict:
    fold_dir = out / f"holdout_{case.name}"
    fold_dir.mkdir(parents=True, exist_ok=True)
    with open(fold_dir / "log.txt", "a") as log:
        if not (fold_dir / "coordmap.onnx").exists() or args.retrain:
            run([sys.executable, "-m", "incusreg.train", "--cases", *others, "--out", fold_dir,
                 "--budget-min", args.budget_min, "--seed", args.seed,
                 "--locator", "skip" if args.hint == "hand-mask" else "train",
                 *train_extra], log)
        cmd = [binary, "eval", case, "--model", fold_dir / "coordmap.onnx", "--map", fold_dir / "atlas_map.json",
               "--views", args.views, "--hint", args.hint, "--refine", args.refine, "--seed", args.seed,
               "-o", fold_dir / "report.json", "--plot", fold_dir / "errors.png"]
        if args.hint == "locate":
            cmd += ["--locator", fold_dir / "locator.onnx"]
        if args.tta:
            cmd += ["--tta"]
        run(cmd, log)
    return json.loads((fold_dir / "report.json").read_text())


def fmt(v, digits):
    return "–" if v is None else f"{v:.{digits}f}"


def table(reports: dict[str, dict]) -> str:
    head = "| held out | frames | found | " + " | ".join(c[0] for c in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (3 + len(COLUMNS))]
    for case, rep in reports.items():
        for key, label in (("real", "real frame"), ("views", "re-views (median)")):
            s = rep["summary"].get(key)
            if not s:
                continue
            cells = [fmt((s.get(name) or {}).get("median"), d) for _, name, d in COLUMNS]
            lines.append(f"| {case} | {label} | {s['found']}/{s['frames']} | " + " | ".join(cells) + " |")
    lines.append("| Zhang et al. (paper) | 30 predicted masks | | < 25 | < 2 | < 3 | 0.55 | | | | |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    train_extra: list[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, train_extra = argv[:i], argv[i + 1:]
    ap = argparse.ArgumentParser(prog="python -m incusreg.crossval", description=__doc__.splitlines()[0],
                                 formatter_class=DefaultsHelpFormatter)
    ap.add_argument("--cases", nargs="+", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--budget-min", type=float, default=6.0, help="training budget per fold (minutes)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--views", type=int, default=30)
    ap.add_argument("--hint", choices=["hand-mask", "locate"], default="hand-mask")
    ap.add_argument("--refine", choices=["off", "fast", "thorough", "region"], default="off")
    ap.add_argument("--tta", action="store_true", help="test-time augmentation in `incusreg eval`")
    ap.add_argument("--retrain", action="store_true", help="train again even where a fold's model exists")
    ap.add_argument("--results", type=Path, default=None, help="write the Markdown table here")
    args = ap.parse_args(argv)
    if len(args.cases) < 2:
        ap.error("leave-one-case-out needs at least two cases")
    for c in args.cases:
        if not c.is_dir():
            ap.error(f"{c} is not a case folder")
    binary = find_binary()
    reports = {}
    for case in args.cases:
        others = [c for c in args.cases if c != case]
        print(f"fold: hold out {case.name}, train on {', '.join(c.name for c in others)}", file=sys.stderr)
        reports[case.name] = fold(case, others, args.out, args, train_extra, binary)
    text = table(reports)
    print(text, end="")
    if args.results:
        typed = argv + (["--", *train_extra] if train_extra else [])
        command = "python -m incusreg.crossval " + shlex.join(map(str, typed))
        args.results.write_text(
            f"# Leave-one-case-out results\n\nMeasured {datetime.date.today().isoformat()} with\n\n"
            f"```\n{command}\n```\n\n{text}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
