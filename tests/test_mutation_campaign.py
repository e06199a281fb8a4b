"""A smoke run of the external mutation campaign (issue 32, tests/reliability/mutate.py): mutated
meshes, camera and pose files and numeric options of `pose` through the release binary, each under a
memory limit and a timeout. None may panic, abort, hang, report a non-finite number or refuse in a
message over 200 characters or one line. docs/reliability.md has the larger campaign's figures.
"""

from __future__ import annotations

import importlib.util
import sys

from conftest import REPO

spec = importlib.util.spec_from_file_location("mutate", REPO / "tests" / "reliability" / "mutate.py")
mutate = importlib.util.module_from_spec(spec)
sys.modules["mutate"] = mutate
spec.loader.exec_module(mutate)

# About 30 s on the shared 2-core machine (300 runs took 26–29 s there); the seed differs from the
# documented campaigns' so that this run adds inputs they did not try.
RUNS = 300
SEED = 32


def test_a_mutation_campaign_finds_no_crash_hang_nan_or_messy_message(incusreg_bin, shared_data):
    mutate.SHARED = shared_data.resolve()  # where conftest found it ($INCUSREG_DATA honoured)
    table, bad = mutate.campaign(RUNS, SEED, str(incusreg_bin))
    assert sum(t["runs"] for t in table.values()) == RUNS
    # Every command the campaign knows was exercised.
    assert set(table) == {"mesh-info", "convert", "render", "render-pose", "pose"}, dict(table)
    report = [f"{kind}: {command} {' '.join(a[:60] for a in argv)}: {err[:300]!r}" for command, kind, argv, err in bad]
    assert not bad, "\n".join(report)


def test_the_classifier_tells_the_failures_apart():
    class Proc:
        def __init__(self, code, out="", err=""):
            self.returncode, self.stdout, self.stderr = code, out.encode(), err.encode()

    assert mutate.classify(Proc(101, err="thread 'main' panicked")) == "panic"
    assert mutate.classify(Proc(-6)) == "abort" and mutate.classify(Proc(134)) == "abort"
    assert mutate.classify(Proc(0, out='{"mspd_px": null}')) == "nan_accepted"
    assert mutate.classify(Proc(0, out='{"x": NaN}')) == "nan_accepted"
    assert mutate.classify(Proc(2, err="incusreg: error: " + "9" * 200 + "\n")) == "messy"
    assert mutate.classify(Proc(2, err="incusreg: error: a\nsecond line\n")) == "messy"
    assert mutate.classify(Proc(2, err="incusreg: error: m.obj: line 3: \"1e3x\" is not a number\n")) == "ok"
