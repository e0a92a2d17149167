"""``furuta run``: the node graph on a scenario, with its metrics."""
from __future__ import annotations

import argparse
import time
from pathlib import Path


from furuta_cli.verbs import SUMMARIES
from furuta_cli.output import emit
from furuta_bringup.runner import RunOptions, run_graph
from furuta_bringup.scenario import ScenarioError, load_scenario
from furuta_cli.output import CliError
from furuta_recorder.recorder_params import RECORDER_TABLE
from furuta_common.params import ParamError

from furuta_analysis.analyze import analyze_bag
from .analyze import human
from furuta_bag.bagfile import BagError


def add_parser(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("run", help=SUMMARIES["run"])
    parser.add_argument("--scenario", required=True, metavar="NAME|FILE")
    parser.add_argument("--plant", choices=("sim", "driver"), default="sim",
                        help="sim: the simulated plant; driver: the hardware driver, on the "
                             "rig named by --device or on the device emulator (real time)")
    parser.add_argument("--device", metavar="PORT", help="driver: the rig's serial port "
                        "(default: start the device emulator)")
    parser.add_argument("--params", action="append", default=[], metavar="FILE",
                        help="parameter YAML for any node (repeatable, later wins)")
    parser.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE")
    parser.add_argument("--bag", metavar="DIR", help="the bag to record (must not exist); "
                        "the nodes' logs and parameters go to DIR.run/")
    parser.add_argument("--topics", metavar="T1,T2", help="topics to record "
                        "(default: every topic of the graph)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed of the plant")
    clock = parser.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", dest="lockstep", action="store_true", default=None,
                       help="simulated time, as fast as the graph goes (default for sim)")
    clock.add_argument("--realtime", dest="lockstep", action="store_false")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.plant == "driver":
        if args.lockstep:
            raise CliError("--plant driver runs in real time (a rig has no lockstep); "
                           "drop --lockstep")
        args.lockstep = False
    elif args.device:
        raise CliError("--device is for --plant driver")
    elif args.lockstep is None:
        args.lockstep = True
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        raise CliError(str(exc)) from None
    bag = Path(args.bag) if args.bag else Path("runs") / (
        time.strftime("%Y%m%d-%H%M%S") + f"-{scenario.name}")
    if bag.exists():
        raise CliError(f"{bag} exists already; a bag is never overwritten")
    run_dir = bag.parent / (bag.name + ".run")
    record = [t for t in args.topics.split(",") if t] if args.topics else None
    if record is not None:
        try:   # the recorder's own check, before any process starts
            RECORDER_TABLE.resolve({"topics": ",".join(record)})
        except ParamError as exc:
            raise CliError(str(exc)) from None
    options = RunOptions(scenario=scenario, run_dir=run_dir, param_files=args.params,
                         sets=args.set, seed=args.seed, lockstep=args.lockstep,
                         bag_path=bag, record_topics=record, plant=args.plant,
                         device=args.device)
    facts, _ = run_graph(options)
    try:
        analysed = analyze_bag(bag)
    except BagError as exc:
        raise CliError(f"the run's bag: {exc}") from None
    result = {"bag": str(bag), "run_dir": str(run_dir), "seed": args.seed, "plant": args.plant,
              "clock": "lockstep" if args.lockstep else "realtime",
              "wall_time_s": facts["wall_time_s"], "realtime_factor": facts["realtime_factor"],
              **analysed}
    emit(result, args.json, _human)
    return 0


def _human(r: dict) -> str:
    head = (f"run {r['scenario']} ({r['clock']}, seed {r['seed']}) in {r['wall_time_s']:.1f} s "
            f"wall ({r['realtime_factor']:.1f}x real time); bag {r['bag']}")
    return head + "\n" + human(r) + f"\nnode logs and parameters: {r['run_dir']}"
