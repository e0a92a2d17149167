"""``furuta nominal``: a rig's physical description to the nominal furuta_sim parameter file.

The closed forms here are written out independently of furuta_sim/nominal.py:
a uniform rod of mass m and length L about one end has its centre of mass at
L/2 and m L^2/12 about it (m L^2/3 about the end); a solid disc m R^2/2; the
model's a = J_pivot, b = J_arm + m_p r^2, c = m_p r l_c, d = m_p g l_c.
"""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from furuta_common.params import load_yaml_parameters
from furuta_sim.model import PendulumParameters
from furuta_sim.nominal import NominalError, load_yaml_text, nominal
from furuta_sim.plant_params import PLANT_TABLE, pendulum_from_values

ROOT = Path(__file__).resolve().parents[1]
RIGS = ROOT / "examples" / "rigs"
REL = 1e-12


def furuta(*args):
    return subprocess.run([sys.executable, "-m", "furuta_cli.cli", *args],
                          capture_output=True, text=True, timeout=60)


def run_nominal(tmp_path, text, name="rig.yaml"):
    """(CompletedProcess, JSON result or None, output path) of `furuta nominal --json`."""
    rig = tmp_path / name
    rig.write_text(text)
    out = tmp_path / (rig.stem + ".nominal.yaml")
    proc = furuta("nominal", str(rig), "--out", str(out), "--json")
    return proc, (json.loads(proc.stdout) if proc.returncode == 0 else None), out


def file_pendulum(out):
    """The PendulumParameters of a written file, loaded as `furuta run --params` loads it."""
    values = PLANT_TABLE.resolve(load_yaml_parameters([str(out)], PLANT_TABLE.node))
    return pendulum_from_values(values), values


def assert_abcd(got, want, rel=REL):
    for key in "abcd":
        g = got[key] if isinstance(got, dict) else getattr(got, key)
        w = want[key] if isinstance(want, dict) else getattr(want, key)
        assert g == pytest.approx(w, rel=rel), key


# ---------------------------------------------------------------------------
# The seed


SEED_RIG = """\
g: 9.81
seed: {l: 0.413, r: 0.235, M: 0.01, J: 0.05, Jp: 0.0009, m: 0.02}
"""


def test_the_seeds_parameters_reproduce_the_seeds_a_b_c_d_exactly(tmp_path):
    proc, result, out = run_nominal(tmp_path, SEED_RIG)
    assert proc.returncode == 0, proc.stderr
    seed = PendulumParameters()
    for key in ("a", "b", "c", "d", "omega"):
        assert result[key] == getattr(seed, key), key
    assert result["a"] == pytest.approx(0.0026057, rel=1e-4)      # README: a = 0.0026...
    assert result["command_scale"] == 1.0
    p, _ = file_pendulum(out)
    assert (p.a, p.b, p.c, p.d) == (seed.a, seed.b, seed.c, seed.d)
    assert p == seed


def test_the_seed_example_file_is_the_seed(tmp_path):
    out = tmp_path / "seed.nominal.yaml"
    proc = furuta("nominal", str(RIGS / "seed.yaml"), "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    assert file_pendulum(out)[0] == PendulumParameters()


def test_the_contract_keys_and_the_human_output(tmp_path):
    proc, result, out = run_nominal(tmp_path, SEED_RIG)
    for key in ("a", "b", "c", "d", "omega", "command_scale", "parameters", "inputs"):
        assert key in result
    assert result["omega"] == pytest.approx(math.sqrt(result["d"] / result["a"]), rel=REL)
    human = furuta("nominal", str(tmp_path / "rig.yaml"), "--out", str(out))
    assert human.returncode == 0 and "omega" in human.stdout and "a = " in human.stdout


# ---------------------------------------------------------------------------
# A rod pendulum on a hub and rod arm, from first principles


def rod_and_hub(m_p, L, m_h, R_h, m_a, L_a, r, g=9.81):
    """The closed forms of a rod pendulum (from its pivot) on a disc hub + rod arm."""
    l_c = L / 2.0
    j_c = m_p * L ** 2 / 12.0
    j_arm = m_h * R_h ** 2 / 2.0 + m_a * L_a ** 2 / 3.0
    return {"l_c": l_c, "J_c": j_c, "J_arm": j_arm,
            "a": m_p * L ** 2 / 3.0, "b": j_arm + m_p * r ** 2,
            "c": m_p * r * L / 2.0, "d": m_p * g * L / 2.0}


ROD_HUB_CASES = [
    # m_p, L, m_h, R_h, m_a, L_a, r
    (0.024, 0.129, 0.0106, 0.0111, 0.095, 0.085, 0.085),
    (0.2, 0.5, 0.3, 0.04, 0.4, 0.3, 0.28),
    (0.005, 0.08, 0.002, 0.005, 0.01, 0.05, 0.045),
]


def rod_hub_yaml(m_p, L, m_h, R_h, m_a, L_a, r):
    return f"""\
pendulum:
  length: {L!r}
  parts: [{{rod: {{mass: {m_p!r}, length: {L!r}}}}}]
arm:
  length: {r!r}
  parts:
    - hub: {{mass: {m_h!r}, radius: {R_h!r}}}
    - rod: {{mass: {m_a!r}, length: {L_a!r}}}
"""


def test_a_rod_and_hub_rig_gives_the_closed_forms(tmp_path):
    case = ROD_HUB_CASES[0]
    want = rod_and_hub(*case)
    proc, result, out = run_nominal(tmp_path, rod_hub_yaml(*case))
    assert proc.returncode == 0, proc.stderr
    assert_abcd(result, want)
    assert result["inputs"]["l_c"] == pytest.approx(want["l_c"], rel=REL)
    assert result["inputs"]["J_c"] == pytest.approx(want["J_c"], rel=REL)
    assert result["inputs"]["J_arm"] == pytest.approx(want["J_arm"], rel=REL)
    assert result["omega"] == pytest.approx(math.sqrt(want["d"] / want["a"]), rel=REL)
    # The written file loads as a plant parameter file, with the same a, b, c, d.
    p, values = file_pendulum(out)
    assert_abcd(p, want)
    assert values["model.l"] == pytest.approx(want["l_c"], rel=REL)
    assert values["model.m"] == pytest.approx(1e-6)


@pytest.mark.parametrize("case", ROD_HUB_CASES)
def test_rod_and_hub_closed_forms_library(case):
    want = rod_and_hub(*case)
    result = nominal(load_yaml_text(rod_hub_yaml(*case)))
    assert_abcd(result.report, want)
    assert_abcd(result.pendulum, want)
    # The file's values as PLANT_TABLE resolves them.
    assert_abcd(pendulum_from_values(PLANT_TABLE.resolve(result.values)), want)


def test_the_plain_mapping_would_not_be_exact():
    """Why the parameters are solved: l = l_c, M = m_p, m = 1e-6 gets d and b off."""
    m_p, L, m_h, R_h, m_a, L_a, r = ROD_HUB_CASES[0]
    want = rod_and_hub(*ROD_HUB_CASES[0])
    plain = PendulumParameters(l=L / 2, r=r, M=m_p, J=want["J_arm"], Jp=m_p * L ** 2 / 12,
                               m=1e-6)
    assert plain.d != pytest.approx(want["d"], rel=1e-6)
    solved = nominal(load_yaml_text(rod_hub_yaml(*ROD_HUB_CASES[0]))).pendulum
    assert solved.d == pytest.approx(want["d"], rel=REL)
    assert solved.r == pytest.approx(r * m_p / (m_p - 0.5e-6), rel=REL)


EQUIVALENT_PENDULUMS = [
    # A rod of 0.024 kg, 0.129 m from the pivot, in several forms.
    "{length: 0.129, parts: [{rod: {mass: 0.024, length: 0.129}}]}",
    "{mass: 0.024, com: 0.0645, inertia_com: 3.3282e-05}",
    "{mass: 0.024, com: 0.0645, inertia_pivot: 0.000133128}",
    "{mass_g: 24, com_mm: 64.5, inertia_com_g_cm2: 332.82}",
    "{parts: [{body: {mass: 0.024, com: 0.0645, inertia_com: 3.3282e-05}}]}",
    # Two halves of the rod.
    "{parts: [{rod: {mass: 0.012, length: 0.0645}}, {rod: {mass: 0.012, length: 0.0645, "
    "start: 0.0645}}]}",
]


@pytest.mark.parametrize("pendulum", EQUIVALENT_PENDULUMS)
def test_equivalent_descriptions_give_the_same_model(pendulum):
    want = rod_and_hub(0.024, 0.129, 0.0106, 0.0111, 0.095, 0.085, 0.085)
    arm = ("{length: 0.085, parts: [{hub: {mass: 0.0106, radius: 0.0111}}, "
           "{rod: {mass: 0.095, length: 0.085}}]}")
    result = nominal(load_yaml_text(f"pendulum: {pendulum}\narm: {arm}\n"))
    assert_abcd(result.report, want, rel=1e-9)


def test_point_masses_and_a_tiny_pendulum_inertia_are_exact():
    """A point-mass pendulum (J_c = 0): the rod mass is raised to keep Jp >= 1e-8."""
    m1, s1, m2, s2, r, j_arm = 0.01, 0.1, 0.005, 0.2, 0.15, 2e-4
    result = nominal(load_yaml_text(f"""\
pendulum: {{parts: [{{point: {{mass: {m1}, distance: {s1}}}}},
                    {{point: {{mass: {m2}, distance: {s2}}}}}]}}
arm: {{length: {r}, inertia: {j_arm}}}
"""))
    m_p = m1 + m2
    want = {"a": m1 * s1 ** 2 + m2 * s2 ** 2, "b": j_arm + m_p * r ** 2,
            "c": r * (m1 * s1 + m2 * s2), "d": 9.81 * (m1 * s1 + m2 * s2)}
    assert_abcd(result.report, want)
    assert_abcd(pendulum_from_values(PLANT_TABLE.resolve(result.values)), want)
    assert result.values["model.Jp"] >= 1e-8


def test_yaml_numbers_like_1e_06_are_numbers():
    assert load_yaml_text("a: 1e-06\nb: .5\nc: 1E3\nd: -2e3\ne: 10\nf: '1e3'\n") == {
        "a": 1e-06, "b": 0.5, "c": 1000.0, "d": -2000.0, "e": 10, "f": "1e3"}
    plain = nominal(load_yaml_text(
        "pendulum: {mass: 0.5, com: 0.5, inertia_com: 0.000001}\n"
        "arm: {length: 0.3, inertia: 1000.0e-3}\n"))
    written = nominal(load_yaml_text(
        "pendulum: {mass: .5, com: 5E-1, inertia_com: 1e-06}\n"
        "arm: {length: 3e-1, inertia: 1E0}\n"))
    assert written.values == plain.values


# ---------------------------------------------------------------------------
# The motor


BODY = ("pendulum: {mass: 0.1, com: 0.2, inertia_com: 1e-4}\n"
        "arm: {length: 0.3, inertia: 0.01}\n")


def test_a_volt_command_scale_limit_and_back_emf(tmp_path):
    # g = 10 for round numbers: K = kt / (R g) = 0.05 / (5 * 10) = 0.001 u/V.
    proc, result, out = run_nominal(tmp_path, "g: 10\n" + BODY + """\
motor: {command: V, limit: 12, torque_constant: 0.05, back_emf_constant: 0.04, resistance: 5}
arm_friction: {coulomb: 0.02, viscous: 0.003}
pendulum_friction: {viscous_mNm_s_per_rad: 0.5}
encoders: {pendulum: 2048, arm: 4096}
sample_period_ms: 2
noise: {theta: 0.001, phi_dot_deg_per_s: 1}
""")
    assert proc.returncode == 0, proc.stderr
    assert result["command_scale"] == pytest.approx(0.001, rel=REL)
    params = result["parameters"]
    assert params["actuator.limit"] == pytest.approx(0.012, rel=REL)         # 12 V * 0.001
    # back-EMF kt ke / (R g) = 0.05 * 0.04 / 50 = 4e-5, plus 0.003 N m s/rad / 10 = 3e-4.
    assert result["inputs"]["motor"]["back_emf_viscous"] == pytest.approx(4e-5, rel=REL)
    assert params["arm_friction.viscous"] == pytest.approx(3.4e-4, rel=REL)
    assert params["arm_friction.coulomb"] == pytest.approx(0.002, rel=REL)   # 0.02 N m / 10
    assert params["pendulum_friction.viscous"] == pytest.approx(5e-5, rel=REL)
    assert params["sensor.counts_theta"] == 2048 and params["sensor.counts_phi"] == 4096
    assert params["sample_period_s"] == pytest.approx(0.002, rel=REL)
    assert params["noise.phi_dot"] == pytest.approx(math.pi / 180, rel=REL)
    _, values = file_pendulum(out)
    for name, value in params.items():
        assert values[name] == pytest.approx(value, rel=REL), name
    assert values["model.g"] == 10.0


def test_the_seeds_volt_command_matches_the_motor_formula():
    """u = kt V / (R g) at g = 9.81, and the gear ratio N: N kt / (R g), N^2 kt ke / (R g)."""
    kt, ke, R, N = 0.0422, 0.0422, 7.5, 3.0
    result = nominal(load_yaml_text(BODY + f"""\
motor: {{command: V, limit: 10, torque_constant: {kt}, back_emf_constant: {ke},
         resistance: {R}, gear_ratio: {N}, rotor_inertia: 1e-6}}
"""))
    assert result.report["command_scale"] == pytest.approx(N * kt / (R * 9.81), rel=REL)
    assert result.values["arm_friction.viscous"] == pytest.approx(N * N * kt * ke / (R * 9.81),
                                                                  rel=REL)
    # The rotor, 1e-6 kg m^2 behind N = 3, adds 9e-6 kg m^2 to b.
    assert result.report["b"] == pytest.approx(0.01 + 9e-6 + 0.1 * 0.3 ** 2, rel=REL)


@pytest.mark.parametrize("motor, scale, limit", [
    ("{command: A, limit: 2, torque_constant: 0.05}", 0.005, 0.01),     # 0.05 / 10
    ("{command: Nm, limit: 0.3}", 0.1, 0.03),                           # 1 / g
    ("{command: u, limit: 0.5}", 1.0, 0.5),
    ("{command: V, limit: 12, torque_limit: 0.05, torque_constant: 0.05, "
     "back_emf_constant: 0.05, resistance: 5}", 0.001, 0.005),           # the torque limit wins
])
def test_other_command_units(motor, scale, limit):
    result = nominal(load_yaml_text("g: 10\n" + BODY + f"motor: {motor}\n"))
    assert result.report["command_scale"] == pytest.approx(scale, rel=REL)
    assert result.values["actuator.limit"] == pytest.approx(limit, rel=REL)
    if "command: V" not in motor:
        assert "arm_friction.viscous" not in result.values     # no back-EMF term


# ---------------------------------------------------------------------------
# Refusals: one line naming the key, exit 1, nothing written


ARM = "arm: {length: 0.1, inertia: 1e-4}\n"
PEND = "pendulum: {mass: 0.02, com: 0.1, inertia_com: 1e-5}\n"
BAD = [
    ("pendulum: {mass: -0.02, com: 0.1, inertia_com: 1e-5}\n" + ARM, "pendulum.mass"),
    ("pendulum: {mass: 0.02, com: 0.2, inertia_com: 1e-5, length: 0.15}\n" + ARM,
     "pendulum.com"),
    ("pendulum: {mass: 0.02, com: 0.1, inertia_com: -1e-6}\n" + ARM, "pendulum.inertia_com"),
    ("pendulum: {mass: 0.02, com: 0.1, inertia_pivot: 1e-4}\n" + ARM, "pendulum.inertia_pivot"),
    ("pendulum: {mass: 0.02, com: 0.1}\n" + ARM, "pendulum.inertia_com"),
    ("pendulum: {parts: [{rod: {mass: 0.02, length: 0.3}}], length: 0.2}\n" + ARM,
     "pendulum.parts[0].rod.length"),
    ("pendulum: {parts: [{point: {mass: 0.02, distance: -0.1}}]}\n" + ARM,
     "pendulum.parts[0].point.distance"),
    (PEND + "arm: {length: 0.1, inertai: 1e-4}\n", "arm.inertai"),
    (PEND + "arm: {inertia: 1e-4}\n", "arm.length"),
    (PEND, "arm"),
    (PEND + "arm: {length: 0.1, parts: [{hub: {mass: -1, radius: 0.01}}]}\n",
     "arm.parts[0].hub.mass"),
    ("pendulum: {mass: '0.02', com: 0.1, inertia_com: 1e-5}\n" + ARM, "pendulum.mass"),
    ("pendulum: {mass: 0.02, mass_g: 20, com: 0.1, inertia_com: 1e-5}\n" + ARM,
     "pendulum.mass_g"),
    (PEND + ARM + "motor: {command: V, limit: 10, torque_constant: 0.04, resistance: 8}\n",
     "motor.back_emf_constant"),
    (PEND + ARM + "motor: {command: W}\n", "motor.command"),
    (PEND + ARM + "motor: {command: V, limit: 0.1, torque_constant: 0.04, resistance: 8, "
     "back_emf_constant: 0.04}\n", "motor.limit"),
    (PEND + ARM + "arm_friction: {coulomb: -0.01}\n", "arm_friction.coulomb"),
    (PEND + ARM + "encoders: {arm: 20.5}\n", "encoders.arm"),
    (PEND + ARM + "sample_period: 0.5\n", "sample_period"),
    ("seed: {l: 0.413, r: 0.235, M: 0.01, J: 0.05, Jp: 0.0009}\n", "seed.m"),
    ("pendulum: [1, 2]\n", "pendulum"),
    ("pendulum: {mass: [unclosed\n", "not YAML"),
]


@pytest.mark.parametrize("text, key", BAD)
def test_bad_descriptions_are_refused_in_one_line(tmp_path, capsys, text, key):
    # In process (the command's own main): a process per case would take minutes;
    # test_nothing_is_written_for_a_refused_file runs the real command.
    from furuta_cli.cli import main
    rig = tmp_path / "rig.yaml"
    rig.write_text(text)
    out = tmp_path / "out.yaml"
    out.write_text("untouched\n")
    code = main(["nominal", str(rig), "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert code == 1
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("furuta nominal: error: ") and key in lines[0]
    assert captured.out == ""
    assert out.read_text() == "untouched\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.yaml", "rig.yaml"]


@pytest.mark.parametrize("text, key", BAD[:12])
def test_bad_descriptions_library(text, key):
    with pytest.raises(NominalError) as info:
        nominal(load_yaml_text(text))
    assert key in str(info.value)


def test_nothing_is_written_for_a_refused_file(tmp_path):
    rig = tmp_path / "rig.yaml"
    rig.write_text("pendulum: {mass: 0, com: 0.1, inertia_com: 1e-5}\n" + ARM)
    out = tmp_path / "out.yaml"
    proc = furuta("nominal", str(rig), "--out", str(out))
    assert proc.returncode == 1 and not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.yaml"]


def test_missing_files_and_folders(tmp_path):
    proc = furuta("nominal", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o.yaml"))
    assert proc.returncode == 1 and "cannot read" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    proc = furuta("nominal", str(RIGS / "seed.yaml"), "--out", str(tmp_path / "no" / "o.yaml"))
    assert proc.returncode == 1 and "--out" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


# ---------------------------------------------------------------------------
# The example rigs


def test_the_qube_servo_3_example(tmp_path):
    out = tmp_path / "qube.yaml"
    proc = furuta("nominal", str(RIGS / "qube_servo_3.yaml"), "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    # Table 2.2 of the QUBE-Servo 3 manual; the pendulum and arm as uniform rods (see the file).
    mp, Lp, mr, Lr, Jh, Jm = 0.024, 0.129, 0.095, 0.085, 0.6e-6, 1.4e-6
    want = {"a": mp * Lp ** 2 / 3, "b": Jh + Jm + mr * Lr ** 2 / 3 + mp * Lr ** 2,
            "c": mp * Lr * Lp / 2, "d": mp * 9.81 * Lp / 2}
    assert_abcd(result, want)
    assert result["command_scale"] == pytest.approx(0.0422 / (7.5 * 9.81), rel=REL)
    p, values = file_pendulum(out)
    assert_abcd(p, want)
    assert values["actuator.limit"] == pytest.approx(10 * 0.0422 / (7.5 * 9.81), rel=REL)
    assert values["arm_friction.viscous"] == pytest.approx(0.0422 ** 2 / (7.5 * 9.81), rel=REL)
    assert values["sensor.counts_theta"] == values["sensor.counts_phi"] == 2048


def test_the_odrive_example(tmp_path):
    out = tmp_path / "odrive.yaml"
    proc = furuta("nominal", str(RIGS / "odrive_rig.yaml"), "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    # macstepien/furuta_pendulum's pendulum_parameters.yaml.
    m1, m2, l1, l2, L1 = 0.040466, 0.009801, 0.05415, 0.096608, 0.093525
    J1, J2, b1, b2 = 5.96237099e-04, 0.000014790595, 1.16511498e-02, 1.7905703040590617e-05
    Kt, R, Kemf = 0.103375, 16.0, 0.00130899693899575
    want = {"a": J2 + m2 * l2 ** 2, "b": J1 + m1 * l1 ** 2 + m2 * L1 ** 2,
            "c": m2 * L1 * l2, "d": m2 * 9.81 * l2}
    assert_abcd(result, want)
    assert result["command_scale"] == pytest.approx(Kt / (R * 9.81), rel=REL)
    p, values = file_pendulum(out)
    assert_abcd(p, want)
    assert values["arm_friction.viscous"] == pytest.approx((b1 + Kt * Kemf / R) / 9.81, rel=REL)
    assert values["pendulum_friction.viscous"] == pytest.approx(b2 / 9.81, rel=REL)
    assert values["actuator.limit"] == pytest.approx(12 * Kt / (R * 9.81), rel=REL)
    assert values["sample_period_s"] == 0.002
    assert values["sensor.counts_theta"] == values["sensor.counts_phi"] == 8192


def test_the_written_file_loads_in_furuta_model(tmp_path):
    out = tmp_path / "odrive.yaml"
    assert furuta("nominal", str(RIGS / "odrive_rig.yaml"), "--out", str(out)).returncode == 0
    model = furuta("model", "--params", str(ROOT / "params" / "furuta_sim.yaml"),
                   "--params", str(out), "--json")
    assert model.returncode == 0, model.stderr
    result = json.loads(model.stdout)
    assert result["h"] == 0.002
    assert result["a"] == pytest.approx(0.009801 * 0.096608 ** 2 + 0.000014790595, rel=REL)
