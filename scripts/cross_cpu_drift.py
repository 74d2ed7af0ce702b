"""Measures how far the data the tests compare with recorded numbers drift on "another CPU".

The suite holds two recorded data sets (``tests/recorded.py``): the ideal-robot episodes and the
shipped held-out policies' card metrics, both recorded on an Intel Xeon. This script recomputes
them here, in a child process per variation, each variation standing in for a CPU that rounds
differently:

* ``ATEN_CPU_CAPABILITY=default``: torch's CPU kernels without AVX2/AVX-512 (the policies' forward);
* ``NPY_DISABLE_CPU_FEATURES``: numpy's SIMD loops of x86-64-v3 and above off;
* ``OPENBLAS_CORETYPE=Nehalem``: OpenBLAS's SSE4 kernels instead of the detected ones (no FMA);
* ``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,...``: glibc's libm (``sin``, ``exp``, ``pow``: in
  MuJoCo and in the compiled step) takes its non-FMA variants;
* ``DUALARM_GYM_CFLAGS=-O0``: the compiled step built without optimisation;
* all of them at once.

It prints, per variation, the largest deviation from the recorded data and from this machine's
own unvaried run, next to the tolerances the tests use. Run from the repository root (a few
minutes on 2 cores):

    .venv/bin/python scripts/cross_cpu_drift.py [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

NUMPY_OFF = "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"
LIBM_OFF = "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX,-FMA4,-AVX512F"
VARIATIONS: dict[str, dict[str, str]] = {
    "this machine": {},
    "ATEN_CPU_CAPABILITY=default": {"ATEN_CPU_CAPABILITY": "default"},
    "NPY_DISABLE_CPU_FEATURES": {"NPY_DISABLE_CPU_FEATURES": NUMPY_OFF},
    "OPENBLAS_CORETYPE=Nehalem": {"OPENBLAS_CORETYPE": "Nehalem"},
    "libm without FMA/AVX": {"GLIBC_TUNABLES": LIBM_OFF},
    "C step at -O0": {"DUALARM_GYM_CFLAGS": "-O0"},
}
VARIATIONS["all at once"] = {k: v for env in VARIATIONS.values() for k, v in env.items()}
CONTINUOUS = ("force_rmse", "err_x", "err_z")


def _child(out: Path, seeds: list[int]) -> None:
    import recorded

    result: dict = {"ideal": {}, "cards": {}}
    for backend in ("native", "numpy"):
        for task in recorded.IDEAL_ENV_IDS:
            result["ideal"][f"{task}/{backend}"] = recorded.ideal_episode(task, backend).tolist()
    for name in recorded.SHIPPED_HELDOUT:
        result["cards"][name] = {str(s): m for s, m in recorded.card_metrics(name, seeds).items()}
    out.write_text(json.dumps(result))


def _measure(env: dict[str, str], seeds: list[int]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.json"
        command = [sys.executable, __file__, "--child", str(out), "--seeds", *map(str, seeds)]
        subprocess.run(command, env={**os.environ, **env}, check=True, cwd=ROOT)
        return json.loads(out.read_text())


def _deviations(got: dict, ref_ideal: dict, ref_cards: dict) -> dict[str, float]:
    """The largest absolute deviation of the ideal episodes per backend, the largest relative one
    of those beyond 1e-9 in size; the largest relative deviation of the cards' per-seed metrics,
    apart for the episodes that hold contact and those that lose it (``out_of_contact > 0`` in the
    reference: impacts make them chaotic), and of the cards' means over the seeds."""
    dev: dict[str, float] = {}
    for backend in ("native", "numpy"):
        a = r = 0.0
        for task in ref_ideal:
            x, y = np.asarray(got["ideal"][f"{task}/{backend}"]), np.asarray(ref_ideal[task])
            d = np.abs(x - y)
            a = max(a, float(d.max()))
            big = np.abs(y) > 1e-9
            r = max(r, float((d[big] / np.abs(y[big])).max()))
        dev[f"ideal {backend} abs"], dev[f"ideal {backend} rel"] = a, r
    held = lost = mean = 0.0
    for name, seeds in ref_cards.items():
        for seed, metrics in seeds.items():
            for k in CONTINUOUS:
                r = abs(got["cards"][name][seed][k] - metrics[k]) / abs(metrics[k])
                if metrics["out_of_contact"] > 0:
                    lost = max(lost, r)
                else:
                    held = max(held, r)
        for k in CONTINUOUS:
            a = np.mean([got["cards"][name][s][k] for s in seeds])
            b = np.mean([m[k] for m in seeds.values()])
            mean = max(mean, abs(a - b) / abs(b))
    dev["cards rel (contact held)"], dev["cards rel (contact lost)"] = held, lost
    dev["cards rel (mean)"] = mean
    return dev


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--json", type=Path, help="also write the deviations and the raw runs here")
    parser.add_argument(
        "--seeds", type=int, nargs="+", help="held-out seeds for the cards (default: the tests' two)"
    )
    parser.add_argument("--only", nargs="+", help="only these variations (labels as printed)")
    args = parser.parse_args(argv)
    if args.child:
        _child(args.child, args.seeds)
        return 0
    import recorded

    from dualarm_gym import agents

    seeds = args.seeds or list(recorded.CARD_SEEDS)
    golden = np.load(recorded.IDEAL_EPISODES)
    ref_ideal = {task: golden[task] for task in recorded.IDEAL_ENV_IDS}
    ref_cards = {}
    for name in recorded.SHIPPED_HELDOUT:
        saved = json.loads((agents.PRETRAINED_DIR / "heldout" / name / "heldout_metrics.json").read_text())
        ref_cards[name] = {
            str(s): {k: saved["per_seed"][str(s)][k] for k in recorded.CARD_METRICS} for s in seeds
        }
    runs = {}
    for label, env in VARIATIONS.items():
        if label == "this machine" or not args.only or label in args.only:
            print(f"measuring: {label} ...", flush=True)
            runs[label] = _measure(env, seeds)
    here = runs["this machine"]
    here_ideal = {t: np.asarray(here["ideal"][f"{t}/native"]) for t in ref_ideal}
    rows = {}
    for label, got in runs.items():
        rows[label] = {
            "against the recording": _deviations(got, ref_ideal, ref_cards),
            "against this machine": _deviations(got, here_ideal, here["cards"]),
        }
    keys = list(next(iter(rows.values()))["against the recording"])
    print(f"\ncards on held-out seeds {seeds}")
    print(f"{'variation':28s} {'against':21s} " + " ".join(f"{k[:24]:>24s}" for k in keys))
    for label, row in rows.items():
        for against, dev in row.items():
            print(f"{label:28s} {against:21s} " + " ".join(f"{dev[k]:24.2e}" for k in keys))
    print(
        f"\ntolerances (tests/recorded.py): ideal native atol {recorded.IDEAL_ATOL:.0e} rtol "
        f"{recorded.IDEAL_RTOL:.0e}; ideal numpy atol {recorded.IDEAL_NUMPY_ATOL:.0e} rtol "
        f"{recorded.IDEAL_NUMPY_RTOL:.0e}; cards rtol {recorded.CARD_RTOL:.0e}"
    )
    if args.json:
        args.json.write_text(json.dumps({"deviations": rows, "seeds": seeds, "runs": runs}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
