"""How long ``furuta gap`` takes on a long recording, against reading it once.

Synthesises a recording offline (the project's controller on the simulated
plant, no ROS) with one effect, ``--minutes`` long at ``--rate`` Hz: a
swing-up, then arm reference steps of +-1 rad every 3 s until the end, with
the pendulum up throughout (checked). It is written as a contract bag by
rosbags' Writer (``test/bag_writer.py``, the sensor's own velocities), then
timed with ``time.perf_counter``:

* baseline, right before, on the same machine: ``furuta analyze BAG --json``
  (reading and summarising the bag, a subprocess) and one nominal one-step
  pass (``furuta_gap.model.one_step`` over every usable interval, in this
  process, after reading the bag);
* ``furuta gap BAG --no-rerun --json`` end to end, a subprocess.

Prints a table and the verdict; asserts nothing about time.

    .venv/bin/python bench/gap_bench.py [--minutes 10] [--rate 100] [--effect coulomb_arm]
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))

from bag_writer import write_contract_bag  # noqa: E402


def reference(t: float) -> float:
    """Balance at 0 until 6 s, then +-1 rad arm steps every 3 s to the end."""
    return 0.0 if t < 6 else (1.0 if (t // 3) % 2 == 0 else -1.0)


def synthesise(minutes: float, rate: float, effect: str, seed: int):
    from furuta_control.control_params import CONTROL_TABLE, config_from_values
    from furuta_control.controller import Controller
    from furuta_control.offline import run_closed_loop
    from furuta_gap.cases import EFFECT_VALUES
    from furuta_sim.plant_params import PLANT_TABLE, plant_from_values
    h = 1.0 / rate
    values = PLANT_TABLE.resolve({**EFFECT_VALUES[effect], "seed": seed, "sample_period_s": h})
    controller = Controller(config_from_values(CONTROL_TABLE.resolve({"sample_period_s": h})))
    return run_closed_loop(plant_from_values(values), controller, minutes * 60.0,
                           reference=reference)


def timed(argv: list[str], timeout: float) -> tuple[float, subprocess.CompletedProcess]:
    start = time.perf_counter()
    out = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
    elapsed = time.perf_counter() - start
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({out.returncode}):\n{out.stderr[-3000:]}")
    return elapsed, out


def one_step_pass(bag: Path) -> tuple[float, float, int]:
    """(s to read the bag into a recording, s of one nominal one-step pass, intervals)."""
    from furuta_analysis.gap_input import recording_from_bag
    from furuta_bringup.plant_config import plant_values
    from furuta_gap.data import usable_intervals
    from furuta_gap.model import make_context, one_step
    start = time.perf_counter()
    rec, _ = recording_from_bag(bag)
    nominal = plant_values()
    ctx = make_context(usable_intervals(rec), nominal)
    read = time.perf_counter() - start
    start = time.perf_counter()
    one_step(nominal, ctx)
    return read, time.perf_counter() - start, ctx.intervals.n


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=100.0, help="sample rate, Hz")
    parser.add_argument("--effect", default="coulomb_arm", help="the truth plant's effect "
                        "(a name of furuta_gap.cases.EFFECT_VALUES)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--keep", metavar="DIR", help="write the bag here and keep it")
    parser.add_argument("--timeout", type=float, default=3600.0,
                        help="of each subprocess, s")
    args = parser.parse_args()
    furuta = [sys.executable, "-m", "furuta_cli.cli"]

    start = time.perf_counter()
    run = synthesise(args.minutes, args.rate, args.effect, args.seed)
    t_sim = time.perf_counter() - start
    theta = run.measured[:, 0]
    after = run.t >= (run.catch_time or np.inf) + 0.5
    up = bool(run.catch_time is not None and np.all(np.abs(theta[after]) < 0.3))
    print(f"synthesised {run.t.size} samples ({args.minutes:g} min at {args.rate:g} Hz, "
          f"{args.effect}) in {t_sim:.1f} s; catch at {run.catch_time} s; pendulum up "
          f"to the end: {up} (max |theta| after the catch "
          f"{float(np.max(np.abs(theta[after]))) if after.any() else float('nan'):.3f} rad); "
          f"arm {run.measured[:, 2].min():.2f}..{run.measured[:, 2].max():.2f} rad")
    if not up:
        print("the pendulum fell: the recording is not the intended one", file=sys.stderr)
        return 1

    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="gap_bench_"))
    bag = work / "bag"
    if bag.exists():
        shutil.rmtree(bag)
    shutil.rmtree(work / "bag.gap", ignore_errors=True)
    work.mkdir(parents=True, exist_ok=True)
    m = run.measured
    start = time.perf_counter()
    write_contract_bag(bag, 1.0 + run.t, m[:, 0], m[:, 2], run.u, names=("arm", "pendulum"),
                       theta_dot=m[:, 1], phi_dot=m[:, 3])
    t_write = time.perf_counter() - start
    size = sum(p.stat().st_size for p in bag.iterdir())
    try:
        t_analyze, out = timed([*furuta, "analyze", str(bag), "--json"], args.timeout)
        samples = json.loads(out.stdout)["samples"]
        t_read, t_one, intervals = one_step_pass(bag)
        t_gap, out = timed([*furuta, "gap", str(bag), "--no-rerun", "--json"], args.timeout)
        result = json.loads(out.stdout)
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    baseline = t_analyze + t_one

    top = result["effects"][0]
    rows = [("samples", f"{samples}"),
            ("usable intervals", f"{intervals}"),
            ("bag size", f"{size / 1e6:.2f} MB"),
            ("write bag (rosbags Writer)", f"{t_write:.2f} s"),
            ("furuta analyze BAG --json", f"{t_analyze:.2f} s"),
            ("  (read into a recording, in process)", f"{t_read:.2f} s"),
            ("one nominal one-step pass", f"{t_one:.2f} s"),
            ("baseline = analyze + one-step", f"{baseline:.2f} s"),
            ("furuta gap BAG --no-rerun --json", f"{t_gap:.2f} s"),
            ("ratio gap / baseline", f"{t_gap / baseline:.1f}"),
            ("verdict", result["verdict"]),
            ("fitted", ", ".join(f"{k} = {v:.5g}" for k, v in top["parameters"].items())
             if result["verdict"] != "none" else "-")]
    width = max(len(k) for k, _ in rows)
    print()
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
