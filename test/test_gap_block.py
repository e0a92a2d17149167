"""``furuta gap --block S``: the held-out block length, and short logs (offline, no ROS graph).

The diagnosis cuts the recording into blocks of ``block_s`` and holds out
every third; both parts need ``_MIN_PART`` intervals. A log too short for
its blocks is refused with the largest round block length that passes the
same rule, and that length then runs. Recordings are offline closed-loop
runs of the plant with arm Coulomb friction (as test_gap_core.py makes them):
8 s at 10 ms, and a short one, 2.2 s at 5 ms (433 usable intervals: no
third 1 s block). About 15 s.
"""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from bag_writer import write_contract_bag
from furuta_control.control_params import CONTROL_TABLE, config_from_values
from furuta_control.controller import Controller
from furuta_control.offline import run_closed_loop
from furuta_gap.data import Recording
from furuta_gap.diagnose import (MIN_BLOCK_SAMPLES, Options, check_block, diagnose, held_out,
                                 largest_block)
from furuta_gap.errors import GapError
from furuta_sim.plant_params import PLANT_TABLE, plant_from_values

TRUTH = {"arm_friction.coulomb": 0.03}
SUGGESTION = re.compile(r"the largest block that works is (\S+) s \(--block (\S+)\)")


def simulate(seconds: float, h: float):
    """An offline closed-loop run (swing-up from hanging) of the truth plant at period ``h``."""
    values = PLANT_TABLE.resolve({**TRUTH, "seed": 1, "sample_period_s": h})
    controller = Controller(config_from_values(CONTROL_TABLE.resolve({"sample_period_s": h})))
    return run_closed_loop(plant_from_values(values), controller, seconds,
                           reference=lambda t: 0.0)


def recording(run) -> Recording:
    return Recording(run.t, run.measured, run.u, run.mode)


def message(call) -> str:
    with pytest.raises(GapError) as info:
        call()
    text = str(info.value)
    assert text and "\n" not in text, text
    return text


@pytest.fixture(scope="module")
def nominal() -> dict:
    return PLANT_TABLE.resolve({})


@pytest.fixture(scope="module")
def short_run():
    return simulate(2.2, 0.005)


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory, short_run):
    path = tmp_path_factory.mktemp("block") / "short"
    m = short_run.measured
    write_contract_bag(path, 1.0 + short_run.t, m[:, 0], m[:, 2], short_run.u,
                       names=("arm", "pendulum"), cmd_delay_ns=1_500_000,
                       theta_dot=m[:, 1], phi_dot=m[:, 3])
    return path


def furuta(*args):
    return subprocess.run([sys.executable, "-m", "furuta_cli.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def one_line_error(out, *reasons) -> str:
    """``furuta gap``'s one-line error, as test_gap_bag checks it."""
    from test_gap_bag import assert_one_line_error
    return assert_one_line_error(out, *reasons)


# ------------------------------------------------------------ the option
def test_the_block_length_changes_the_held_out_blocks(nominal):
    """Blocks of 0.5 s instead of 1 s: another held-out set, every third 0.5 s block."""
    rec = recording(simulate(8.0, 0.01))
    default = diagnose(rec, nominal)
    half = diagnose(rec, nominal, options=Options(block_s=0.5))
    assert default.result["data"]["block_s"] == 1.0
    assert half.result["data"]["block_s"] == 0.5
    stamps = rec.t[default.ctx.k]
    for d, block in ((default, 1.0), (half, 0.5)):
        index = np.floor((stamps - stamps[0]) / block).astype(int)
        assert np.array_equal(d.test, index % 3 == 2), block
        assert d.result["gap"]["heldout_intervals"] == int(d.test.sum())
        # Runs of held-out intervals are the blocks: none longer than one block.
        edges = np.flatnonzero(np.diff(np.r_[0, d.test.astype(int), 0]))
        longest = (edges[1::2] - edges[::2]).max()
        assert longest == pytest.approx(block / 0.01, abs=1), (block, longest)
    assert not np.array_equal(default.test, half.test)
    print(f"\nheld out: 1.0 s blocks {int(default.test.sum())} intervals, 0.5 s blocks "
          f"{int(half.test.sum())}; verdicts {default.result['verdict']}, "
          f"{half.result['verdict']}")


# ------------------------------------------------------------- short logs
def test_a_short_log_names_the_largest_block_and_that_block_runs(short_run, nominal):
    rec = recording(short_run)
    text = message(lambda: diagnose(rec, nominal))
    print(f"\n{text}")
    assert text.startswith("433 usable intervals (2.16 s) are too few to hold out blocks of "
                           "1.0 s: ")
    found = SUGGESTION.search(text)
    assert found and found.group(1) == found.group(2), text
    best = float(found.group(2))
    d = diagnose(rec, nominal, options=Options(block_s=best))
    assert d.result["data"]["block_s"] == best
    assert d.result["gap"]["heldout_intervals"] >= 100
    # The largest at two significant digits: every round length above it up to 1 s fails,
    # with the same suggestion.
    for above in np.round(np.arange(best + 0.01, 1.0, 0.01), 2):
        assert SUGGESTION.search(message(
            lambda: diagnose(rec, nominal, options=Options(block_s=float(above))))).group(2) \
            == found.group(2), above


def test_the_suggestion_follows_the_same_rule_as_the_check():
    """largest_block on bare stamps: the split rule (held_out, 100 and 100 intervals)."""
    h = 0.005
    stamps = np.arange(433) * h
    best = largest_block(stamps, h)
    test = held_out(stamps, best, 3)
    assert test.sum() >= 100 and (~test).sum() >= 100
    bigger = held_out(stamps, best + 0.01, 3)
    assert bigger.sum() < 100
    # Too few intervals for any block (a third of 250 is under 100): none.
    assert largest_block(np.arange(250) * h, h) is None


def test_a_log_no_block_fits_says_so(short_run, nominal):
    rec = recording(short_run)      # holding out every tenth block: under 100 of 433
    text = message(lambda: diagnose(rec, nominal, options=Options(holdout_every=10)))
    assert "hold out" in text and f"no block of {MIN_BLOCK_SAMPLES} samples or more" in text


def test_blocks_of_too_few_samples_are_refused_with_the_shortest_that_is_taken(short_run,
                                                                                nominal):
    rec = recording(short_run)
    text = message(lambda: diagnose(rec, nominal, options=Options(block_s=0.02)))
    assert text == ("blocks of 0.02 s are 4 samples at 5.0 ms; a block needs at least 10 "
                    "samples (0.05 s: --block 0.05)")
    for bad in (0.0, -1.0, math.nan, math.inf):
        assert "not a positive number" in message(lambda: check_block(bad, 0.01))
    check_block(0.05, 0.005)        # exactly 10 samples is taken


# ------------------------------------------------------------ the command
@pytest.mark.quick      # the quick loop's one `furuta gap BAG` from the command line
def test_furuta_gap_block_on_a_short_bag(short_bag, tmp_path):
    """The refusal is one line naming --block S; ``--block S`` then diagnoses the bag."""
    refused = one_line_error(furuta("gap", short_bag, "--no-rerun", "--json",
                                    "--out", tmp_path / "default"),
                             str(short_bag), "too few to hold out blocks of 1.0 s")
    print(f"\n{refused}")
    assert not (tmp_path / "default").exists()
    block = SUGGESTION.search(refused).group(2)
    out = furuta("gap", short_bag, "--no-rerun", "--json", "--block", block,
                 "--out", tmp_path / "fitted")
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["data"]["block_s"] == float(block)
    assert json.loads((tmp_path / "fitted" / "gap.json").read_text())["data"]["block_s"] \
        == float(block)


def test_bad_block_values_give_one_line(short_bag, tmp_path):
    cases = {
        "0": ("argument --block", "'0' is not a positive number of seconds"),
        "-1": ("argument --block", "'-1' is not a positive number of seconds"),
        "nan": ("argument --block", "not a positive number"),
        "inf": ("argument --block", "not a positive number"),
        "abc": ("argument --block", "'abc' is not a positive number of seconds"),
        "0.001": (str(short_bag), "0.2 samples at 5.0 ms", "--block 0.05"),
    }
    commands = [("gap", short_bag, "--no-rerun", "--json", "--block", value,
                 "--out", tmp_path / f"out{i}") for i, value in enumerate(cases)]
    commands.append(("gap", "validate", "--block", "0.5", "--work", tmp_path / "work"))
    with ThreadPoolExecutor(max_workers=2) as pool:
        outs = list(pool.map(lambda argv: furuta(*argv), commands))
    for (value, reasons), out in zip(cases.items(), outs):
        print(f"--block {value}: {one_line_error(out, *reasons)}")
    print(one_line_error(outs[-1], "--block: not an option of 'furuta gap validate'"))
    assert not any(p.name.startswith("out") or p.name == "work" for p in tmp_path.iterdir())
