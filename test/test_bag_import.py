"""``furuta bag import``: a rig's CSV or .mat log into a contract bag (no ROS graph).

Truth data are offline runs of the ``furuta_sim`` plant: a closed loop (the
project's controller: swing-up, balance, arm steps) of a plant with an arm
Coulomb friction of 0.03 u, and an open loop with the command held for 1 s
at a time, both at 500 Hz. They are written as a rig would log them: time in
ms, angles in degrees, the pendulum from hanging and counted the other way,
the arm counted the other way, the command in volts through a motor's
constants; or in encoder counts at a fixed rate without velocities; or as
MATLAB v5 and v7.3 files. Checked: the imported bag holds the truth to the
log's printed precision (exactly, from .mat); ``furuta gap`` on it gives the
verdict and fitted values of a bag written directly from the truth; bad
input is one line, exit code 1 and no bag; the sign check warns, naming the
option, for each wrong sign; ``--save-map`` then ``--map`` makes the same bag.
"""
from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import yaml

from bag_writer import write_contract_bag

H = 0.002                       # 500 Hz
SECONDS = 12.0
N = int(round(SECONDS / H))
TRUTH = {"arm_friction.coulomb": 0.03}
#: The rig's motor: u = k_t N V / (R g).
MOTOR = {"torque_constant": 0.1, "resistance": 2.0, "gear_ratio": 10.0,
         "back_emf_constant": 0.1}
K_VOLT = MOTOR["torque_constant"] * MOTOR["gear_ratio"] / (MOTOR["resistance"] * 9.81)
#: Printed decimals of the CSV: time ms, angles deg, velocities deg/s, volts.
DECIMALS = {"time": 3, "angle": 6, "velocity": 5, "volts": 6}
ANGLE_TOL = 0.5 * 10.0 ** -DECIMALS["angle"] * math.pi / 180 + 1e-12       # rad
VELOCITY_TOL = 0.5 * 10.0 ** -DECIMALS["velocity"] * math.pi / 180 + 1e-12  # rad/s
U_TOL = 0.5 * 10.0 ** -DECIMALS["volts"] * K_VOLT + 1e-15                   # u
#: The rig CSV's columns, and its conventions (with the motor's constants).
COLUMNS = ("--time", "time_ms", "--time-unit", "ms", "--arm", "arm_deg",
           "--pendulum", "pend_deg", "--arm-velocity", "arm_vel",
           "--pendulum-velocity", "pend_vel", "--command", "volts")
CONVENTIONS = ("--angle-unit", "deg", "--pendulum-zero", "hanging", "--pendulum-sign", "-1",
               "--arm-sign", "-1", "--command-unit", "V",
               *[x for k, v in MOTOR.items() for x in (f"--{k.replace('_', '-')}", str(v))])
RIG_OPTIONS = COLUMNS + CONVENTIONS
ERROR = "furuta bag import: error: "


# --------------------------------------------------------------------- helpers
def furuta(*args, timeout=300):
    """``python -m furuta_cli.cli ARGS`` as a user would run ``furuta``."""
    return subprocess.run([sys.executable, "-m", "furuta_cli.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ))


def furuta_many(commands, workers=2):
    """Several ``furuta`` invocations, two at a time (the machine has two cores)."""
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda args: furuta(*args), commands))


def one_json(out) -> dict:
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Traceback" not in out.stderr, out.stderr[-3000:]
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 1, out.stdout[:2000]
    return json.loads(lines[0])


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def steps_reference(t: float) -> float:
    """Balance at 0 until 6 s, then arm steps of +-1 rad every 3 s (the gap scenario's)."""
    return 0.0 if t < 6 else (1.0 if (t // 3) % 2 == 0 else -1.0)


def plant(values: dict):
    from furuta_sim.plant_params import PLANT_TABLE, plant_from_values
    # h / substeps = 0.2 ms, within the plant's 5 ms.
    return plant_from_values(PLANT_TABLE.resolve({**values, "seed": 1, "sample_period_s": H}))


@functools.lru_cache(maxsize=None)
def closed_loop():
    """(t, measured (n, 4) theta, theta_dot, phi, phi_dot, u) of the closed-loop truth."""
    from furuta_control.control_params import CONTROL_TABLE, config_from_values
    from furuta_control.controller import Controller
    from furuta_control.offline import run_closed_loop
    controller = Controller(config_from_values(CONTROL_TABLE.resolve({"sample_period_s": H})))
    run = run_closed_loop(plant(TRUTH), controller, SECONDS, reference=steps_reference)
    assert run.catch_time is not None and run.catch_time < 5.0, run.catch_time
    return run.t, run.measured, run.u


#: The open loop's command: a level per second, logged when set, from sample FIRST_COMMAND.
FIRST_COMMAND = 7
LEVELS = (0.05, -0.05, -0.05, 0.05, 0.08, -0.08, -0.03, 0.03, 0.0, 0.06,
          -0.06, -0.06, 0.06, 0.04, -0.04, 0.02, -0.02, 0.07, -0.07, 0.0)


@functools.lru_cache(maxsize=None)
def open_loop():
    """(t, measured, u, logged) of the pendulum hanging, the command held 1 s at a time.

    ``u`` is 0 before sample FIRST_COMMAND (the log has no command there),
    then LEVELS[j] from FIRST_COMMAND + 500 j; ``logged`` marks the samples at
    which the log writes the command (once a second, when it is set).
    """
    p = plant(TRUTH)
    per = int(round(1.0 / H))
    k = np.arange(N)
    u = np.where(k < FIRST_COMMAND, 0.0,
                 np.array(LEVELS)[np.minimum((k - FIRST_COMMAND) // per, len(LEVELS) - 1)])
    logged = (k >= FIRST_COMMAND) & ((k - FIRST_COMMAND) % per == 0)
    t, x = np.empty(N), np.empty((N, 4))
    for i in range(N):
        t[i] = p.time
        x[i] = p.measure()
        p.step(float(u[i]))
    return t, x, u, logged


def rig_signals(t, x, u) -> dict:
    """The truth as the rig logs it: ms, degrees, the pendulum from hanging and reversed,
    the arm reversed, volts."""
    return {"time_ms": t * 1000.0,
            "arm_deg": np.degrees(-x[:, 2]),
            "pend_deg": np.degrees(-wrap(x[:, 0] - np.pi)),
            "arm_vel": np.degrees(-x[:, 3]),
            "pend_vel": np.degrees(-x[:, 1]),
            "volts": u / K_VOLT}


FORMATS = {"time_ms": DECIMALS["time"], "arm_deg": DECIMALS["angle"],
           "pend_deg": DECIMALS["angle"], "arm_vel": DECIMALS["velocity"],
           "pend_vel": DECIMALS["velocity"], "volts": DECIMALS["volts"]}


def write_rig_csv(path: Path, signals: dict, *, delimiter=";", logged=None, drop=(),
                  blank=()) -> Path:
    """A rig's CSV: comment lines, a header, ``delimiter``; the command only on ``logged``
    rows (empty elsewhere), rows ``drop`` left out and the pendulum of rows ``blank`` empty."""
    names = list(FORMATS)
    lines = ["# Furuta rig log", "# angles in degrees, pendulum from hanging",
             delimiter.join(names)]
    drop, blank = set(drop), set(blank)
    for k in range(signals["time_ms"].size):
        if k in drop:
            continue
        fields = [f"{signals[c][k]:.{FORMATS[c]}f}" for c in names]
        if logged is not None and not logged[k]:
            fields[-1] = ""
        if k in blank:
            fields[names.index("pend_deg")] = ""
        lines.append(delimiter.join(fields))
        if k == 10:
            lines.append("# a comment in the middle")
    path.write_text("\n".join(lines) + "\n")
    return path


def write_mat73(path: Path, variables: dict) -> Path:
    """A MATLAB v7.3 file as MATLAB writes it: HDF5 behind a 512-byte header, each array
    stored column-major (HDF5 sees it transposed), with its MATLAB_class attribute."""
    import h5py
    with h5py.File(path, "w", userblock_size=512) as f:
        for name, value in variables.items():
            ds = f.create_dataset(name, data=np.asarray(value, dtype=float).T)
            ds.attrs["MATLAB_class"] = np.bytes_("double")
    text = (b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 "
            b"HDF5 schema 1.00 .")
    with open(path, "r+b") as stream:          # text, subsystem offset, version 0x0200, 'IM'
        stream.write(text.ljust(116, b" ") + b" " * 8 + b"\x00\x02" + b"IM")
    return path


def bag_rows(path: Path) -> dict:
    """The states and commands of a bag, and their receive times."""
    from furuta_bag.bagfile import read_bag
    bag = read_bag(path)
    js = bag.messages["/furuta/joint_states"]
    cmd = bag.messages["/furuta/command"]
    stamp = np.array([m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for _, m in js])
    order = [list(m.name) for _, m in js]
    assert all(o == ["arm", "pendulum"] for o in order)
    pos = np.array([m.position for _, m in js])
    vel = np.array([m.velocity for _, m in js])
    data = np.array([m.data for _, m in cmd])
    return {"stamp_ns": stamp, "recv_ns": np.array([r for r, _ in js]),
            "theta": pos[:, 1], "phi": pos[:, 0], "theta_dot": vel[:, 1], "phi_dot": vel[:, 0],
            "u": data[:, 0], "answered_s": data[:, 1],
            "cmd_recv_ns": np.array([r for r, _ in cmd]), "custom_data": bag.custom_data}


def assert_matches_truth(rows: dict, t, x, u, *, angle_tol, velocity_tol, u_tol):
    """The bag's states and commands equal the truth within the tolerances."""
    assert np.array_equal(rows["stamp_ns"], np.round(t * 1e9).astype(np.int64))
    theta_err = np.max(np.abs(wrap(rows["theta"] - x[:, 0])))
    errors = {"theta": theta_err, "phi": np.max(np.abs(rows["phi"] - x[:, 2])),
              "theta_dot": np.max(np.abs(rows["theta_dot"] - x[:, 1])),
              "phi_dot": np.max(np.abs(rows["phi_dot"] - x[:, 3])),
              "u": np.max(np.abs(rows["u"] - u))}
    print("largest errors:", {k: f"{v:.3g}" for k, v in errors.items()})
    assert errors["theta"] <= angle_tol and errors["phi"] <= angle_tol, errors
    assert errors["theta_dot"] <= velocity_tol and errors["phi_dot"] <= velocity_tol, errors
    assert errors["u"] <= u_tol, errors
    assert np.all((rows["theta"] > -np.pi) & (rows["theta"] <= np.pi))
    # Each command answers its state (data[1] its stamp), received a quarter
    # period after it and before the next state.
    assert np.allclose(rows["answered_s"], rows["stamp_ns"] * 1e-9, rtol=0, atol=1e-9)
    assert np.array_equal(rows["recv_ns"], rows["stamp_ns"])
    delay = rows["cmd_recv_ns"] - rows["stamp_ns"]
    assert np.all(delay == int(round(H / 4 * 1e9)))
    assert np.all(rows["cmd_recv_ns"][:-1] < rows["stamp_ns"][1:])


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict:
    """The logs, written once: name -> path."""
    root = tmp_path_factory.mktemp("logs")
    t, x, u = closed_loop()
    rig = rig_signals(t, x, u)
    out = {"root": root}
    out["csv"] = write_rig_csv(root / "rig.csv", rig)
    to, xo, uo, logged = open_loop()
    out["sparse"] = write_rig_csv(root / "sparse.csv", rig_signals(to, xo, uo), delimiter=",",
                                  logged=logged)
    out["damaged"] = write_rig_csv(root / "damaged.csv", rig, drop=range(3000, 3010),
                                   blank=(4000, 4001, 5000))
    # Encoder counts (4096 a turn), no header, spaces, no time column, no velocities,
    # the command in N m; the rig counts as this project does.
    counts = 4096 / (2 * np.pi)
    lines = [f"{x[k, 2] * counts:.4f}  {x[k, 0] * counts:.4f}  {u[k] * 9.81:.7f}"
             for k in range(t.size)]
    out["counts"] = root / "counts.txt"
    out["counts"].write_text("\n".join(lines) + "\n")
    from scipy.io import savemat
    out["mat5"] = root / "rig5.mat"
    savemat(out["mat5"], {"t_ms": rig["time_ms"], "arm_deg": rig["arm_deg"],
                          "pend_deg": rig["pend_deg"], "arm_vel": rig["arm_vel"],
                          "pend_vel": rig["pend_vel"], "motor": {"volts": rig["volts"]}},
            oned_as="column")
    out["mat73"] = write_mat73(root / "rig73.mat",
                               {"rig": np.column_stack([rig[c] for c in FORMATS])})
    return out


@pytest.fixture(scope="module")
def imported(logs) -> dict:
    """name -> (bag, JSON) of every good import, made two at a time."""
    root = logs["root"]
    jobs = {
        "csv": (logs["csv"], *RIG_OPTIONS, "--save-map", root / "rig_map.yaml"),
        "sparse": (logs["sparse"], *RIG_OPTIONS),
        "damaged": (logs["damaged"], *RIG_OPTIONS),
        "counts": (logs["counts"], "--rate", "500", "--arm", "0", "--pendulum", "1",
                   "--command", "2", "--angle-unit", "counts:4096", "--command-unit", "Nm"),
        # A later option wins, as argparse does.
        "mat5": (logs["mat5"], *RIG_OPTIONS, "--time", "t_ms", "--command", "motor.volts"),
        "mat73": (logs["mat73"], "--matrix", "rig", "--time", "0", "--time-unit", "ms",
                  "--arm", "1", "--pendulum", "2", "--arm-velocity", "3",
                  "--pendulum-velocity", "4", "--command", "rig:5", *CONVENTIONS),
        "wrong_pendulum_sign": (logs["csv"], *RIG_OPTIONS, "--pendulum-sign", "1"),
        "wrong_arm_sign": (logs["csv"], *RIG_OPTIONS, "--arm-sign", "1"),
        "wrong_zero": (logs["csv"], *RIG_OPTIONS, "--pendulum-zero", "upright"),
    }
    outs = furuta_many([(*("bag", "import", path, "--out", root / f"{name}.bag", "--json"),
                         *options) for name, (path, *options) in jobs.items()])
    result = {}
    for name, out in zip(jobs, outs):
        r = one_json(out)
        print(f"{name}: states {r['states']}, held {r['held_commands']}, skipped "
              f"{r['skipped']}, signs {r['sign_check']['verdict']}, warnings {r['warnings']}")
        result[name] = (root / f"{name}.bag", r, out.stderr)
    return result


# ------------------------------------------------------------- 1. the rig's CSV
def test_a_rig_csv_is_the_truth_to_its_printed_precision(logs, imported):
    """Time in ms, degrees, a reversed pendulum from hanging, a reversed arm, volts: the bag
    holds the truth's angles, velocities and u to the CSV's printed digits, every command
    answering its state, and the metadata records the source and the mapping."""
    t, x, u = closed_loop()
    bag, r, stderr = imported["csv"]
    for key in ("bag", "states", "commands", "skipped_rows"):
        assert key in r, key
    assert r["bag"] == str(bag) and r["states"] == r["commands"] == N
    assert r["skipped_rows"] == 0 and r["held_commands"] == 0
    assert r["sample_period_s"] == pytest.approx(H, rel=1e-9)
    assert r["velocities"] == {"pendulum": "column pend_vel", "arm": "column arm_vel"}
    assert r["command_scale"] == pytest.approx(K_VOLT, rel=1e-12)
    assert r["back_emf_viscous"] == pytest.approx(
        MOTOR["gear_ratio"] ** 2 * MOTOR["torque_constant"] * MOTOR["back_emf_constant"]
        / (MOTOR["resistance"] * 9.81))
    assert r["warnings"] == [] and "warning" not in stderr, r["warnings"]
    assert r["format"].startswith("CSV (semicolon")
    rows = bag_rows(bag)
    assert_matches_truth(rows, t, x, u, angle_tol=ANGLE_TOL, velocity_tol=VELOCITY_TOL,
                         u_tol=U_TOL)
    custom = rows["custom_data"]
    assert custom["source_sha256"] == hashlib.sha256(logs["csv"].read_bytes()).hexdigest()
    assert Path(custom["source_file"]) == logs["csv"].resolve()
    assert yaml.safe_load(custom["import_map"]) == r["map"]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    assert not list(bag.glob(".segments"))


def test_sparse_commands_are_held_and_samples_before_the_first_dropped(imported):
    """A command logged once a second (empty fields between) is held until the next value;
    the samples before the first command are dropped and counted; u is the truth's."""
    t, x, u, logged = open_loop()
    bag, r, _ = imported["sparse"]
    kept = slice(FIRST_COMMAND, None)
    n = N - FIRST_COMMAND
    assert r["states"] == r["commands"] == n
    assert r["skipped"] == {"non_finite": 0, "before_first_command": FIRST_COMMAND}
    assert r["skipped_rows"] == FIRST_COMMAND
    assert r["command_values"] == int(logged.sum()) == math.ceil((N - FIRST_COMMAND) / 500)
    assert r["held_commands"] == n - r["command_values"]
    assert any("held" in note for note in r["notes"]), r["notes"]
    assert any("before the first command" in note for note in r["notes"]), r["notes"]
    assert_matches_truth(bag_rows(bag), t[kept], x[kept], u[kept], angle_tol=ANGLE_TOL,
                         velocity_tol=VELOCITY_TOL, u_tol=U_TOL)
    # The hanging pendulum swung by the arm's accelerations shows the model's signs too.
    assert r["sign_check"]["verdict"] == "consistent", r["sign_check"]


def test_counts_at_a_fixed_rate_without_velocities(imported):
    """Encoder counts, no header, space-delimited, no time column (--rate), no velocity
    columns: the velocities are the angles' central differences on the grid."""
    t, x, u = closed_loop()
    bag, r, _ = imported["counts"]
    assert r["velocities"] == {"pendulum": "central difference", "arm": "central difference"}
    assert r["format"] == "CSV (whitespace-delimited)"
    rows = bag_rows(bag)
    tol = 0.5e-4 * 2 * np.pi / 4096 + 1e-12          # rad: half the last printed digit
    truth = np.column_stack([x[:, 0], np.gradient(np.unwrap(x[:, 0]), t),
                             x[:, 2], np.gradient(x[:, 2], t)])
    # A difference of two angles each within tol, over two periods (one at the ends).
    assert_matches_truth(rows, t, truth, u, angle_tol=tol, velocity_tol=2 * tol / H,
                         u_tol=0.5e-7 / 9.81 + 1e-15)
    assert r["sign_check"]["verdict"] == "consistent", r["sign_check"]


def test_missing_rows_and_gaps_are_counted_and_warned(imported):
    """Ten rows cut out (a jump in time) and three rows without a pendulum angle: the
    jump is one warning with its count, the rows are skipped and counted."""
    bag, r, stderr = imported["damaged"]
    assert r["states"] == N - 10 - 3
    assert r["skipped"]["non_finite"] == 3 and r["skipped_rows"] == 3
    assert r["missing_samples"] == 10
    jumps = [w for w in r["warnings"] if w.startswith("time jumps")]
    assert len(jumps) == 1 and "10 sample(s) missing" in jumps[0], r["warnings"]
    # Sample k > 10 is on line k + 5 (three lines before the data, a comment after
    # sample 10), less the ten rows cut out before sample 3010.
    assert f"line {3010 + 5 - 10}" in jumps[0], jumps
    assert any("3 row(s)" in w for w in r["warnings"]), r["warnings"]
    assert "furuta bag import: warning: time jumps" in stderr
    rows = bag_rows(bag)
    gap = np.diff(rows["stamp_ns"])
    assert sorted(set(gap.tolist())) == [2_000_000, 4_000_000, 6_000_000, 22_000_000]


# ------------------------------------------------------------- 2. .mat files
@pytest.mark.parametrize("name", ["mat5", "mat73"])
def test_mat_files_give_the_truth_exactly(logs, imported, name):
    """MATLAB v5 (a variable per signal, the command in a struct) and v7.3 (one matrix,
    stored transposed as MATLAB does): the bag is the truth to float precision, and the
    diagnosis' recording of it is the directly written bag's."""
    from scipy.io import loadmat
    from scipy.io.matlab import matfile_version
    if name == "mat73":
        assert matfile_version(str(logs[name])) == (2, 0)
        with pytest.raises(NotImplementedError):
            loadmat(str(logs[name]))              # scipy leaves v7.3 to an HDF5 reader
    t, x, u = closed_loop()
    bag, r, _ = imported[name]
    assert r["states"] == r["commands"] == N and r["warnings"] == []
    assert r["format"] == {"mat5": "MATLAB v5", "mat73": "MATLAB v7.3 (HDF5)"}[name]
    assert_matches_truth(bag_rows(bag), t, x, u, angle_tol=1e-12, velocity_tol=1e-10,
                         u_tol=1e-14)


# --------------------------------------------------------- 3. the gap diagnosis
@pytest.fixture(scope="module")
def gap_results(logs, imported, tmp_path_factory):
    """``furuta gap`` of the imported CSV bag and of a bag written directly from the truth,
    against a nominal plant without the arm's Coulomb friction (the truth's noise, 500 Hz)."""
    from furuta_sim.plant_params import PLANT_TABLE
    root = tmp_path_factory.mktemp("gap")
    t, x, u = closed_loop()
    direct = root / "direct"
    # Another program's bag: commands without a stamp, received half a period late.
    write_contract_bag(direct, t, x[:, 0], x[:, 2], u, names=("arm", "pendulum"),
                       cmd_delay_ns=1_000_000, theta_dot=x[:, 1], phi_dot=x[:, 3])
    truth = PLANT_TABLE.resolve(TRUTH)
    nominal = {"sample_period_s": H, "arm_friction.coulomb": 0.0,
               **{k: truth[k] for k in truth if k.startswith("noise.")}}
    nominal_file = root / "nominal.yaml"
    nominal_file.write_text(yaml.safe_dump({"furuta_sim": {"ros__parameters": nominal}}))
    bags = {"direct": direct, "imported": imported["csv"][0]}
    outs = furuta_many([("gap", bag, "--params", nominal_file, "--no-rerun", "--json",
                         "--out", root / f"{name}.gap") for name, bag in bags.items()])
    return {name: one_json(out) for name, out in zip(bags, outs)}


def test_the_gap_diagnosis_of_the_imported_bag_is_the_direct_bags(gap_results):
    """Same verdict, and the fitted Coulomb level and held-out reduction agree to far within
    the fit's uncertainty: the CSV's rounding (0.5e-6 deg, 0.5e-5 deg/s, 0.5e-6 V) is
    below 1e-4 of the sensor noise (0.2e-3 rad, 3.8e-3 rad/s), so it moves the residual
    by that share of its noise floor and the fit by about that share of its sigma."""
    direct, imported = gap_results["direct"], gap_results["imported"]
    top_d, top_i = direct["effects"][0], imported["effects"][0]
    key = "arm_friction.coulomb"
    print(f"direct: {direct['verdict']} {top_d['parameters']} +- {top_d['uncertainty']} "
          f"reduction {top_d['heldout_reduction']:.6f}; imported: {imported['verdict']} "
          f"{top_i['parameters']} reduction {top_i['heldout_reduction']:.6f}")
    assert direct["verdict"] == imported["verdict"] == "coulomb_arm"
    assert direct["data"]["usable"] == imported["data"]["usable"]
    assert top_d["parameters"][key] == pytest.approx(0.03, abs=3 * top_d["uncertainty"][key])
    assert abs(top_i["parameters"][key] - top_d["parameters"][key]) \
        <= 0.01 * top_d["uncertainty"][key]
    assert top_i["heldout_reduction"] == pytest.approx(top_d["heldout_reduction"], abs=1e-3)
    shares = {c["name"]: c["share"] for c in imported["channels"]}
    assert shares == pytest.approx({c["name"]: c["share"] for c in direct["channels"]},
                                   abs=1e-3)


def test_the_mat_bags_are_the_direct_bags_recording(imported):
    """The .mat imports (exact doubles) give the diagnosis the same recording as the direct
    bag, to float precision, so its diagnosis is the direct bag's (it is deterministic)."""
    from furuta_analysis.gap_input import recording_from_bag
    t, x, u = closed_loop()
    for name in ("mat5", "mat73"):
        rec, _ = recording_from_bag(imported[name][0])
        assert np.allclose(rec.t, t, rtol=0, atol=1e-9)
        assert np.allclose(wrap(rec.x[:, 0] - x[:, 0]), 0, atol=1e-12)
        assert np.allclose(rec.x[:, 1:], x[:, 1:], rtol=0, atol=1e-10)
        assert np.allclose(rec.u, u, rtol=0, atol=1e-14)


# --------------------------------------------------------------- 4. sign check
def test_the_sign_check_names_each_wrong_sign(imported):
    """With the right signs the fit is the model's (alpha = d/a near 31 /s^2, beta = -c/a
    near -0.37, the command accelerating the arm); each wrong choice is one warning naming
    the option to change."""
    right = imported["csv"][1]["sign_check"]
    print("right:", right)
    assert right["verdict"] == "consistent"
    assert right["alpha"] == pytest.approx(31.1, rel=0.05)
    assert right["beta"] == pytest.approx(-0.373, rel=0.15)
    assert right["r2"] > right["r2_flipped"]
    assert right["arm_gain"] > 0
    expected = {"wrong_pendulum_sign": ("pendulum_sign", "--pendulum-sign -1"),
                "wrong_arm_sign": ("arm_sign", "--arm-sign -1"),
                "wrong_zero": ("pendulum_zero", "--pendulum-zero hanging")}
    for name, (verdict, option) in expected.items():
        _, r, stderr = imported[name]
        s = r["sign_check"]
        print(f"{name}: {s['verdict']} alpha {s['alpha']:.4g} beta {s['beta']:.4g} "
              f"r2 {s['r2']:.3f}/{s['r2_flipped']:.3f} arm gain {s['arm_gain']:.4g}")
        assert s["verdict"] == verdict, s
        assert len(r["warnings"]) == 1, r["warnings"]
        assert f"try {option}" in r["warnings"][0], r["warnings"]
        assert stderr.count("furuta bag import: warning:") == 1
    assert imported["wrong_pendulum_sign"][1]["sign_check"]["r2"] \
        < imported["wrong_pendulum_sign"][1]["sign_check"]["r2_flipped"]
    assert imported["wrong_arm_sign"][1]["sign_check"]["arm_gain"] < 0
    assert imported["wrong_zero"][1]["sign_check"]["alpha"] < 0


# ----------------------------------------------------------- 5. --save-map, --map
def test_a_saved_map_makes_the_same_bag_and_options_override_it(logs, imported, tmp_path):
    """``--save-map`` then ``--map`` alone gives the same messages; an option on the
    command line overrides the map's (here the arm sign, which the sign check then flags)."""
    map_file = logs["root"] / "rig_map.yaml"
    saved = yaml.safe_load(map_file.read_text())
    assert saved == imported["csv"][1]["map"] and saved["pendulum_zero"] == "hanging"
    again, override = tmp_path / "again", tmp_path / "override"
    outs = furuta_many([("bag", "import", logs["csv"], "--map", map_file, "--out", again,
                         "--json"),
                        ("bag", "import", logs["csv"], "--map", map_file, "--out", override,
                         "--arm-sign", "1", "--json")])
    one_json(outs[0])
    first, second = bag_rows(imported["csv"][0]), bag_rows(again)
    for key in ("stamp_ns", "recv_ns", "theta", "phi", "theta_dot", "phi_dot", "u",
                "answered_s", "cmd_recv_ns"):
        assert np.array_equal(first[key], second[key]), key
    assert first["custom_data"] == second["custom_data"]
    r = one_json(outs[1])
    assert r["map"]["arm_sign"] == 1 and r["sign_check"]["verdict"] == "arm_sign"
    assert np.array_equal(bag_rows(override)["phi"], -first["phi"])


# ------------------------------------------------------------------ 6. errors
@pytest.fixture(scope="module")
def bad_inputs(logs) -> dict:
    """name -> (argv after ``furuta``, reasons expected in the line, bag that must not exist)."""
    root = logs["root"] / "bad"
    root.mkdir()
    text = logs["csv"].read_text().splitlines()
    backwards = root / "backwards.csv"
    lines = list(text)
    lines[100], lines[101] = lines[101], lines[100]          # two rows swapped
    backwards.write_text("\n".join(lines) + "\n")
    no_command = root / "no_command.csv"
    no_command.write_text("\n".join(text[:3] + [";".join(line.split(";")[:-1]) + ";"
                                                for line in text[3:200] if line[0] != "#"]))
    # scipy reads a zero among the first four bytes as a MATLAB v4 header: random bytes with
    # none there are no MAT file at all, and with one there a broken v4 file (both seeded:
    # os.urandom made this case fail about one run in sixty).
    noise = np.random.default_rng(7).integers(1, 256, size=3000, dtype=np.uint8).tobytes()
    garbage = root / "garbage.mat"
    garbage.write_bytes(noise)
    broken_v4 = root / "broken_v4.mat"
    broken_v4.write_bytes(b"\x00" + noise[1:])
    bad_map = root / "bad_map.yaml"
    bad_map.write_text("arm: arm_deg\npendulum: pend_deg\ncommand: volts\ntime: time_ms\n"
                       "angel_unit: deg\n")
    existing = root / "existing"
    existing.mkdir()
    rig = (logs["csv"],)
    cases = {
        # Lines 101 and 102 (samples 96 and 97) swapped.
        "backwards": ((backwards, *RIG_OPTIONS), ["time goes backwards at line 102"]),
        "degrees_as_radians": ((*rig, *RIG_OPTIONS, "--angle-unit", "rad"),
                               ["--angle-unit rad", "pendulum", "deg"]),
        "existing_out": ((*rig, *RIG_OPTIONS), ["exists already", "never overwritten"]),
        "unknown_column": ((*rig, *RIG_OPTIONS, "--arm", "arm"),
                           ["no column 'arm'", "arm_deg"]),
        "missing_resistance": ((*rig, *[o for o in RIG_OPTIONS if o != "--resistance"
                                         and o != str(MOTOR["resistance"])]),
                               ["--command-unit V", "--resistance"]),
        "time_and_rate": ((*rig, *RIG_OPTIONS, "--rate", "500"), ["--time", "--rate", "not both"]),
        "no_time": ((*rig, "--arm", "arm_deg", "--pendulum", "pend_deg", "--command", "volts"),
                    ["--time COL", "--rate HZ"]),
        "bad_sign": ((*rig, *RIG_OPTIONS, "--pendulum-sign", "2"), ["--pendulum-sign", "1 or -1"]),
        "no_command_values": ((no_command, *RIG_OPTIONS), ["command column volts has no value"]),
        "missing_file": ((root / "nope.csv", *RIG_OPTIONS), ["nope.csv", "no such file"]),
        "garbage_mat": ((garbage, *RIG_OPTIONS), ["not a MATLAB .mat file"]),
        "broken_v4_mat": ((broken_v4, *RIG_OPTIONS), ["unreadable MATLAB file"]),
        "mat_missing_variable": ((logs["mat5"], *RIG_OPTIONS), ["no variable 'time_ms'", "t_ms"]),
        "unknown_map_key": ((*rig, "--map", bad_map), ["unknown key 'angel_unit'"]),
        "csv_with_matrix": ((*rig, *RIG_OPTIONS, "--matrix", "rig"), ["--matrix", "not a .mat"]),
    }
    out = {}
    for name, (argv, reasons) in cases.items():
        bag = existing if name == "existing_out" else root / f"{name}.bag"
        out[name] = (("bag", "import", argv[0], "--out", bag, "--json", *argv[1:]), reasons,
                     None if name == "existing_out" else bag)
    return out


def test_bad_input_is_one_line_exit_1_and_no_bag(bad_inputs, capsys):
    """Each bad input gives its reason in one line on stderr, exit code 1, nothing on stdout
    and no bag folder (the existing one is left as it was). Run in this process (``furuta``
    is cli.main), and the first once more as a command."""
    from furuta_cli import cli
    for name, (argv, reasons, bag) in bad_inputs.items():
        code = cli.main([str(a) for a in argv])
        out = capsys.readouterr()
        lines = out.err.strip().splitlines()
        print(f"{name}: {lines[-1] if lines else code}", file=sys.__stdout__)
        assert code == 1, (name, code, out.err[-2000:])
        assert len(lines) == 1 and lines[0].startswith(ERROR), (name, out.err[-2000:])
        for reason in reasons:
            assert reason in lines[0], (name, reason, lines[0])
        assert out.out == ""
        if bag is not None:
            assert not bag.exists(), name
    existing = Path(bad_inputs["existing_out"][0][4])
    assert existing.is_dir() and not list(existing.iterdir())
    argv, reasons, bag = next(iter(bad_inputs.values()))
    out = furuta(*argv)
    assert out.returncode == 1 and out.stdout == "" and not bag.exists()
    assert out.stderr.strip().splitlines() == [line for line in [out.stderr.strip()]
                                               if line.startswith(ERROR)]


def test_a_write_that_fails_midway_leaves_no_bag(tmp_path, monkeypatch):
    """An interruption while the bag is being written removes the folder."""
    from furuta_bag import bagfile, log_import as bag_import
    t, x, u = closed_loop()
    table = bag_import.Table(kind="test", rows=200, columns={
        "t": t[:200], "a": x[:200, 2], "p": x[:200, 0], "u": u[:200]})
    data = bag_import.convert(table, bag_import.build_map(
        {"time": "t", "arm": "a", "pendulum": "p", "command": "u"}))
    calls = {"n": 0}
    serialize = bagfile.TYPESTORE.serialize_cdr

    def failing(msg, typename):
        calls["n"] += 1
        if calls["n"] > 150:
            raise KeyboardInterrupt
        return serialize(msg, typename)
    monkeypatch.setattr(bagfile.TYPESTORE, "serialize_cdr", failing)
    with pytest.raises(KeyboardInterrupt):
        bag_import.write_bag(tmp_path / "bag", data, {})
    assert not (tmp_path / "bag").exists()


# ------------------------------------------------------------ 7. the pieces
def test_delimiters_decimal_commas_and_column_numbers(tmp_path):
    """Comma, semicolon (with decimal commas), tab and spaces are told apart; a header or
    none; '#' lines skipped; a short row's last fields are empty."""
    from furuta_bag.log_import import read_csv
    texts = {"comma": "# c\nt,a,b\n0,1.5,2\n1,2.5,\n",
             "semicolon": "t;a;b\n0;1,5;2\n1;2,5\n",
             "tab": "t\ta\tb\n0\t1.5\t2\n1\t2.5\tNaN\n",
             "whitespace": "# no header\n0  1.5 2\n1   2.5\n"}
    for name, text in texts.items():
        path = tmp_path / f"{name}.csv"
        path.write_text(text)
        cols = ["0", "1", "2"] if name == "whitespace" else ["t", "a", "2"]
        table = read_csv(path, cols)
        assert table.kind == f"CSV ({name}-delimited)", table.kind
        assert np.array_equal(table.columns[cols[1]], [1.5, 2.5]), name
        assert table.columns[cols[2]][0] == 2 and np.isnan(table.columns[cols[2]][1]), name


def test_held_commands_and_merged_maps():
    """hold() forward-fills and marks; a command-line --rate or --command-scale replaces a
    map's time column or command unit instead of conflicting with it."""
    from furuta_bag.log_import import LogImportError, build_map, hold, merge_maps
    held, mask = hold(np.array([np.nan, 1.0, np.nan, np.nan, 2.0, np.nan]))
    assert np.array_equal(held[1:], [1, 1, 1, 2, 2]) and np.isnan(held[0])
    assert mask.tolist() == [False, False, True, True, False, True]
    base = {"arm": "a", "pendulum": "p", "command": "c", "time": "t", "time_unit": "ms",
            "command_unit": "V", "resistance": 2.0, "torque_constant": 0.1}
    m = build_map(merge_maps(base, {"rate": "100", "command_scale": "0.5", "arm": None}))
    assert m.time is None and m.rate == 100 and m.command_unit == "u"
    assert m.command_scale == 0.5 and m.arm == "a"
    with pytest.raises(LogImportError, match="not both"):
        build_map({**base, "rate": 100})


def test_the_grid_follows_a_jittery_clock_and_refuses_time_going_back():
    """Times jittering by up to a fifth of a period on a clock 100 ppm off its nominal rate
    keep their slots (no drift over 20000 samples); one time half a period off is one
    jitter warning; a time that goes back is an error naming its row."""
    from furuta_bag.log_import import LogImportError, sample_grid, time_warnings
    rng = np.random.default_rng(1)
    n, h = 20000, 0.002 * (1 + 1e-4)
    t = h * np.arange(n) + rng.uniform(-0.2, 0.2, n) * h
    t[777] += 0.3 * h                       # 0.3 to 0.5 of a period off
    t -= t[0]
    grid = sample_grid(t, lambda i: f"row {i}")
    assert np.array_equal(grid.slots, np.arange(n))
    assert grid.h == pytest.approx(h, rel=1e-5)
    warnings, missing = time_warnings(grid, t, lambda i: f"row {i}")
    assert missing == 0 and len(warnings) == 1 and "at row 777" in warnings[0], warnings
    t[5000] = t[4999] - 1e-4
    with pytest.raises(LogImportError, match="time goes backwards at row 5000"):
        sample_grid(t, lambda i: f"row {i}")


def test_a_velocity_column_in_another_unit_or_sign_is_warned():
    """Angles in degrees with the arm velocity in rad/s (57 times too small) and the
    pendulum velocity counted the other way: one warning each, naming the option."""
    from furuta_bag.log_import import Table, build_map, convert
    t, x, u = closed_loop()
    k = slice(0, 3000)
    table = Table(kind="test", rows=3000, columns={
        "t": t[k], "a": np.degrees(x[k, 2]), "p": np.degrees(x[k, 0]),
        "va": x[k, 3], "vp": -np.degrees(x[k, 1]), "u": u[k]})
    data = convert(table, build_map({"time": "t", "arm": "a", "pendulum": "p",
                                     "arm_velocity": "va", "pendulum_velocity": "vp",
                                     "command": "u", "angle_unit": "deg"}))
    found = [w for w in data.warnings if "times this column" in w]
    print(found)
    assert len(found) == 2, data.warnings
    arm, = [w for w in found if w.startswith("--arm-velocity va")]
    pend, = [w for w in found if w.startswith("--pendulum-velocity vp")]
    assert "57.3 times" in arm and "-1 times" in pend, found


def test_a_merged_stream_log_takes_each_command_from_its_own_time(tmp_path):
    """PlotJuggler's CSV of a rig (the public ODrive rig's logs are such): the state rows
    carry the sample's stamp, the command has rows of its own with only a receive time,
    once a second. With --command-time each command drives the states from its time on;
    an arm that has spun five turns is no reason to suspect degrees."""
    t, x, u, logged = open_loop()
    spun = 10 * np.pi                                 # the arm five turns on
    lines = ["__time,/cmd/data.0,/js/stamp,/js/arm,/js/arm_vel,/js/pend,/js/pend_vel"]
    epoch = 1_707_670_562.0
    for k in range(N):
        if logged[k]:                                 # received just before state k
            lines.append(f"{epoch + t[k] - 2e-4:.6f},{u[k]:.9f},,,,,")
        lines.append(f"{epoch + t[k] + 3e-4:.6f},,{epoch + t[k]:.9f},{x[k, 2] + spun:.9f},"
                     f"{x[k, 3]:.9f},{x[k, 0]:.9f},{x[k, 1]:.9f}")
    log = tmp_path / "merged.csv"
    log.write_text("\n".join(lines) + "\n")
    bag = tmp_path / "bag"
    r = one_json(furuta("bag", "import", log, "--out", bag, "--json", "--time", "/js/stamp",
                        "--command-time", "__time", "--command", "/cmd/data.0",
                        "--arm", "/js/arm", "--arm-velocity", "/js/arm_vel",
                        "--pendulum", "/js/pend", "--pendulum-velocity", "/js/pend_vel",
                        "--time-origin", "zero"))
    rows = bag_rows(bag)
    k = np.arange(FIRST_COMMAND, N)
    assert r["states"] == k.size and r["skipped"]["before_first_command"] == FIRST_COMMAND
    assert np.max(np.abs(rows["u"] - u[k])) < 1e-9
    assert np.max(np.abs(rows["phi"] - (x[k, 2] + spun))) < 1e-8
    assert np.max(np.abs(wrap(rows["theta"] - x[k, 0]))) < 1e-8
    # Without --command-time the command rows' missing stamps hide every command.
    out = furuta("bag", "import", log, "--out", tmp_path / "bag2", "--time", "/js/stamp",
                 "--command", "/cmd/data.0", "--arm", "/js/arm", "--pendulum", "/js/pend")
    assert out.returncode == 1 and "has no value" in out.stderr
    assert not (tmp_path / "bag2").exists()


def test_the_test_bag_writer_lands_each_command_before_the_next_state_at_500_hz(tmp_path):
    """test/bag_writer.py's default command delay is a fraction of the period: at 500 Hz a
    fixed 2 ms used to put every command on the next sample."""
    from bag_writer import write_contract_bag
    from furuta_bag.bagfile import read_bag
    t = np.arange(200) * 0.002
    write_contract_bag(tmp_path / "b", t, np.zeros(200), np.zeros(200), np.arange(200.0))
    bag = read_bag(tmp_path / "b")
    states = [r for r, _ in bag.messages["/furuta/joint_states"]]
    commands = [r for r, _ in bag.messages["/furuta/command"]]
    assert all(s < c < s + 2_000_000 for s, c in zip(states, commands))
