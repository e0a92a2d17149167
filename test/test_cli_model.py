"""``furuta model`` (CONTRACT.md keys) and the CLI's error behaviour."""
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import PARAMS


def furuta(*args):
    return subprocess.run([sys.executable, "-m", "furuta_cli.cli", *args],
                          capture_output=True, text=True, timeout=60)


def test_model_json_has_the_contract_keys():
    out = furuta("model", "--json", "--params", str(PARAMS / "furuta_sim.yaml"))
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    for key in ("a", "b", "c", "d", "omega", "A", "B", "Ad", "Bd"):
        assert key in result
    assert np.round(np.array(result["Bd"])[:, 0], 4).tolist() == [-0.0036, -0.7127, 0.0096,
                                                                   1.9125]
    assert np.array(result["A"]).shape == (4, 4) and np.array(result["B"]).shape == (4, 1)


def test_model_bilinear_and_h():
    result = json.loads(furuta("model", "--json", "--method", "bilinear", "--h", "0.004").stdout)
    assert result["h"] == 0.004 and result["method"] == "bilinear"
    assert result["Bd"][0][0] == 0.0


def test_model_human_output_names_the_matrices():
    out = furuta("model")
    assert out.returncode == 0 and "Ad =" in out.stdout and "omega" in out.stdout


@pytest.mark.parametrize("args, words", [
    (("model", "--h", "-1"), "must be positive"),
    (("model", "--params", "/nonexistent.yaml"), "cannot read parameter file"),
])
def test_errors_are_one_line(args, words):
    out = furuta(*args)
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and out.stdout == ""
