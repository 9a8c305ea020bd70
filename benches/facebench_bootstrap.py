"""The paper's bootstrapping round on a facebench suite: register, build a
model from the registrations, register again with that model as the prior.

    python benches/facebench_bootstrap.py --binary target/release/morphface \
        --suite /tmp/facebench-dev --first-round build/bench-facebench/prior \
        --work build/bench-facebench [--facebench ../shared/facebench]

`--first-round` holds the first round's registrations (`<case>.ply`, e.g.
what facebench_suite.py wrote with the built-in prior). The cases are split
in two halves (even and odd positions); each half is registered again with
a model built (`build-model --align similarity`, every face its own
identity: a suite has one face per person) from the other half's
registrations, so no case is registered with a model that has seen it.
Both rounds are scored by facebench's own suite_eval.py. Asserts nothing:
it prints what a second round gives.
"""

import argparse
import statistics
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from facebench_suite import register, score  # noqa: E402


def build_model(binary, meshes, out):
    manifest = out.with_suffix(".csv")
    manifest.write_text("mesh,identity,expression\n" + "".join(f"{m},{m.stem},neutral\n" for m in meshes))
    p = subprocess.run([binary, "build-model", "--manifest", str(manifest), "--out", str(out),
                        "--identity-components", str(len(meshes) - 1), "--expression-components", "0",
                        "--align", "similarity"], capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"build-model failed: {p.stderr.strip()}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--binary", required=True)
    ap.add_argument("--suite", required=True, type=Path)
    ap.add_argument("--first-round", required=True, type=Path)
    ap.add_argument("--work", required=True, type=Path)
    ap.add_argument("--facebench", type=Path, default=Path(__file__).resolve().parent.parent.parent / "shared/facebench")
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--jobs", type=int, default=1)
    a = ap.parse_args()
    cases = [ln.strip() for ln in open(a.suite / "cases.txt") if ln.strip()]
    halves = [cases[0::2], cases[1::2]]
    second = a.work / "bootstrap"
    second.mkdir(parents=True, exist_ok=True)
    for held_out, train in ((halves[0], halves[1]), (halves[1], halves[0])):
        model = second / f"model_without_{held_out[0]}.npz"
        build_model(a.binary, [(a.first_round / f"{c}.ply").resolve() for c in train], model)
        with ThreadPoolExecutor(a.jobs) as pool:
            list(pool.map(lambda c: register(a.binary, a.suite / c, second, ["--prior", str(model)]), held_out))
    first_scores = score(a.python, a.facebench, a.suite, a.first_round)
    second_scores = score(a.python, a.facebench, a.suite, second)

    def vis(s, c):
        return s[c]["corr_visible"]["mm"]["mean"] if c in s else float("nan")

    print(f"{'case':30s} {'round 1':>8s} {'round 2':>8s}")
    for c in cases:
        print(f"{c:30s} {vis(first_scores, c):8.3f} {vis(second_scores, c):8.3f}")
    done = [c for c in cases if c in first_scores and c in second_scores]
    print(f"{'MEAN (' + str(len(done)) + ' cases)':30s} {statistics.mean(vis(first_scores, c) for c in done):8.3f} "
          f"{statistics.mean(vis(second_scores, c) for c in done):8.3f}"
          f"   (round 2: each half with a {len(halves[1]) - 1}-mode model built from the other half's round-1 registrations)")


if __name__ == "__main__":
    main()
