"""External mutation campaign (issue 32): mutate the shared cases' files and the CLI's numeric
options, run each through the release binary under a memory limit and a timeout, and tabulate
panics, aborts, hangs, accepted non-finite output and messy errors per command.

    .venv/bin/python tests/reliability/mutate.py --runs 300 --seed 0 [--bin target/release/incusreg]

Deterministic for a seed. docs/reliability.md has the table of a run and the command.
"""

import argparse
import random
import re
import resource
import subprocess
import sys
import tempfile
from collections import Counter, defaultdict
from pathlib import Path

SHARED = (Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "ossicles").resolve()
KINDS = ["runs", "panic", "abort", "hang", "nan_accepted", "messy"]
NUMBERS = [
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e200",
    "5e-324",
    "0",
    "-1",
    "99999999999999999999",
    "9" * 300,
    "4294967295",
    "2147483647",
]
NUMBER = re.compile(rb"-?\d+(\.\d+)?(e-?\d+)?")
MEMORY_BYTES = 4 << 30
TIMEOUT_S = 60


def mutate(data: bytes, rng: random.Random) -> bytes:
    kind = rng.randrange(4)
    b = bytearray(data)
    if kind == 0 and b:  # byte flips
        for _ in range(rng.randint(1, 8)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif kind == 1:  # truncation
        b = b[: rng.randrange(len(b) + 1)]
    elif kind == 2 and b:  # duplicated or deleted chunk
        i = rng.randrange(len(b))
        j = min(len(b), i + rng.randint(1, 256))
        b = b[:i] + b[i:j] * 2 + b[j:] if rng.random() < 0.5 else b[:i] + b[j:]
    else:  # a number replaced
        spans = [m.span() for m in NUMBER.finditer(bytes(b[:200_000]))]
        if spans:
            i, j = rng.choice(spans)
            b = b[:i] + rng.choice(NUMBERS).encode() + b[j:]
    return bytes(b)


def limit():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))


def classify(proc) -> str:
    err = proc.stderr.decode(errors="replace")
    out = proc.stdout.decode(errors="replace")
    if proc.returncode == 101 or "panicked" in err:
        return "panic"
    if proc.returncode < 0 or proc.returncode == 134:
        return "abort"
    # null is legitimate for absent fields; for these numeric figures it stood for NaN/inf.
    if proc.returncode == 0 and re.search(
        r"\bNaN\b|\binf\b|Infinity|\"(surface_area_mm2|reprojection_rmse_px|mspd_px|cam_t_m2c)\": null",
        out,
    ):
        return "nan_accepted"
    if proc.returncode != 0 and (len(err) > 200 or err.count("\n") > 1):
        return "messy"
    return "ok"


def cases(binary: str, tmp: Path, rng: random.Random):
    case = SHARED / "cases" / rng.choice(["5997", "6088", "6742"])
    mesh = (case / "ossicles.obj").read_bytes()
    choice = rng.randrange(6)
    m = tmp / "m.obj"
    if choice <= 1:
        m.write_bytes(mutate(mesh, rng))
        return "mesh-info", [binary, "mesh-info", str(m), "--json"]
    if choice == 2:
        m.write_bytes(mutate(mesh, rng))
        return "convert", [binary, "convert", str(m), str(tmp / "out.ply")]
    if choice == 3:
        cam = tmp / "camera.json"
        cam.write_bytes(mutate((SHARED / "camera.json").read_bytes(), rng))
        return "render", [
            binary,
            "render",
            str(case / "ossicles.obj"),
            "--pose",
            str(case / "gt_cam_T_obj.txt"),
            "--camera",
            str(cam),
            "-o",
            str(tmp / "r.png"),
        ]
    if choice == 4:
        pose = tmp / "gt.txt"
        pose.write_bytes(mutate((case / "gt_cam_T_obj.txt").read_bytes(), rng))
        return "render-pose", [
            binary,
            "render",
            str(case / "ossicles.obj"),
            "--pose",
            str(pose),
            "--camera",
            str(SHARED / "camera.json"),
            "-o",
            str(tmp / "r.png"),
        ]
    option, value = rng.choice(
        [
            ("--depth", None),
            ("--bbox", None),
            ("--prior-weight", None),
            ("--mask-threshold", None),
            ("--threads", None),
            ("--uv-tolerance", None),
        ]
    )
    value = ",".join(rng.choice(NUMBERS) for _ in range(4 if option == "--bbox" else 1))
    extra = ["--refine", "fast"] if option in ("--depth", "--prior-weight") else []
    return "pose", [
        binary,
        "pose",
        str(case / "frame.png"),
        "--mesh",
        str(case / "ossicles.obj"),
        option,
        value,
        *extra,
    ]


def campaign(runs: int, seed: int, binary: str):
    """`runs` mutated runs of `binary`, deterministic for `seed`: the counts per command (of
    `KINDS`) and the runs that were not ok as (command, kind, argv, stderr)."""
    rng = random.Random(seed)
    table = defaultdict(Counter)
    bad = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for _ in range(runs):
            command, argv = cases(binary, tmp, rng)
            try:
                p = subprocess.run(argv, capture_output=True, timeout=TIMEOUT_S, preexec_fn=limit)
                kind, err = classify(p), p.stderr.decode(errors="replace")
            except subprocess.TimeoutExpired:
                kind, err = "hang", ""
            table[command]["runs"] += 1
            table[command][kind] += 1
            if kind != "ok":
                bad.append((command, kind, argv[2:], err))
    return table, bad


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--bin", default="target/release/incusreg")
    a = ap.parse_args()
    if not SHARED.is_dir():
        print(f"skipped: {SHARED} not found", file=sys.stderr)
        return 0
    table, bad = campaign(a.runs, a.seed, a.bin)
    print("| command | " + " | ".join(KINDS) + " |")
    print("|---|" + "---|" * len(KINDS))
    for command in sorted(table):
        print(f"| `{command}` | " + " | ".join(str(table[command][c]) for c in KINDS) + " |")
    for command, kind, args, err in bad[:20]:
        print(f"{kind}: {command} {' '.join(x[:60] for x in args)}: {err[:300]!r}", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
