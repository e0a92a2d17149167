"""``furuta``'s help and the verbs it imports: a command loads only its own verb's libraries."""
import subprocess
import sys

import pytest

from furuta_cli.cli import build_parser, main
from furuta_cli.verbs import SUMMARIES

#: Libraries that take a second or more to import here (numpy, which every verb uses, is not).
HEAVY = ("scipy", "rclpy", "rosbags", "furuta_gap", "furuta_bringup", "furuta_sim")


def _imported_after(code: str) -> list[str]:
    """The HEAVY packages a fresh interpreter holds after running ``code``."""
    probe = (f"import sys\n{code}\n"
             f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return eval(out.stdout.strip().splitlines()[-1])


def test_the_top_level_help_imports_no_verb_library():
    assert _imported_after("from furuta_cli.cli import main\n"
                           "try:\n    main(['--help'])\nexcept SystemExit:\n    pass") == []


def test_a_verb_imports_its_own_libraries_and_not_the_others():
    """``furuta model`` needs the discretisation (scipy, furuta_sim), not the gap diagnosis,
    the bags or rclpy."""
    loaded = _imported_after("from furuta_cli.cli import build_parser\nbuild_parser('model')")
    assert "furuta_sim" in loaded
    assert not {"furuta_gap", "rclpy", "rosbags"} & set(loaded), loaded


@pytest.mark.parametrize("verb", list(SUMMARIES))
def test_every_verb_has_its_full_help_and_the_listing_its_summary(verb, capsys):
    with pytest.raises(SystemExit) as stop:
        main([verb, "--help"])
    assert stop.value.code == 0
    own = capsys.readouterr().out
    assert own.startswith(f"usage: furuta {verb}")
    with pytest.raises(SystemExit):
        main(["--help"])
    listing = " ".join(capsys.readouterr().out.split())
    assert f"{verb} {' '.join(SUMMARIES[verb].split())}" in listing


def test_the_whole_parser_and_the_one_verb_parser_agree():
    """Every verb parsed by the parser built for it and by the whole one alike."""
    argv = ["model", "--h", "0.005", "--method", "bilinear"]
    assert vars(build_parser("model").parse_args(argv)) == vars(build_parser().parse_args(argv))


def test_an_unknown_verb_is_one_line_with_exit_code_1(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["nope"])
    assert stop.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "invalid choice: 'nope'" in err[0]
