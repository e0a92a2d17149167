"""The packages' layout: every import points down, none reaches into a private name.

"Down" is what each package's ``package.xml`` declares: a package may import
itself and the project packages it depends on there, directly or through
them, and the declared dependencies have no cycle. A library package (no
console script) holds no node and no argparse. The checks read the source
(``ast``), so they need no ROS and import nothing.
"""
from __future__ import annotations

import ast
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PREFIX = "furuta_"
DEPEND_TAGS = ("depend", "exec_depend", "build_depend", "build_export_depend")


def declared() -> dict[str, set[str]]:
    """Each project package -> the project packages its package.xml depends on."""
    out = {}
    for xml in sorted(SRC.glob(f"{PREFIX}*/package.xml")):
        root = ET.parse(xml).getroot()
        deps = {e.text.strip() for tag in DEPEND_TAGS for e in root.iter(tag) if e.text}
        out[root.findtext("name")] = {d for d in deps if d.startswith(PREFIX)}
    return out


def closure(graph: dict[str, set[str]], name: str) -> set[str]:
    """Everything ``name`` depends on, directly or not (ValueError on a cycle through it)."""
    seen: set[str] = set()
    stack = [(name, (name,))]
    while stack:
        node, path = stack.pop()
        for dep in graph.get(node, ()):
            if dep == name:
                raise ValueError(" -> ".join(path + (dep,)))
            if dep not in seen:
                seen.add(dep)
                stack.append((dep, path + (dep,)))
    return seen


def imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line, module, names) of every absolute import in a file; names empty for ``import X``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module, [a.name for a in node.names]))
    return out


def attribute_uses(path: Path) -> list[tuple[int, str]]:
    """(line, dotted) of every ``a.b.c`` in a file whose root is a project package."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Attribute):
            parts = []
            inner = node
            while isinstance(inner, ast.Attribute):
                parts.append(inner.attr)
                inner = inner.value
            if isinstance(inner, ast.Name) and inner.id.startswith(PREFIX):
                out.append((node.lineno, ".".join([inner.id] + parts[::-1])))
    return out


def sources(package: str) -> list[Path]:
    return sorted((SRC / package / package).rglob("*.py"))


def violations(graph: dict[str, set[str]], files: dict[str, list[Path]]) -> list[str]:
    """Every import of one package into another that is not below it, or into a private name."""
    found = []
    for package, paths in files.items():
        allowed = closure(graph, package) | {package}
        for path in paths:
            where = path.relative_to(SRC) if path.is_relative_to(SRC) else path
            for line, module, names in imports(path):
                top = module.split(".")[0]
                if not top.startswith(PREFIX) or top == package:
                    continue
                if top not in allowed:
                    found.append(f"{where}:{line}: {package} imports {module}, which is not "
                                 f"below it (its package.xml: {', '.join(sorted(graph[package]))})")
                private = [p for p in module.split(".")[1:] + names if p.startswith("_")]
                if private:
                    found.append(f"{where}:{line}: {package} imports the private "
                                 f"{', '.join(private)} of {module}")
            for line, dotted in attribute_uses(path):
                top = dotted.split(".")[0]
                if top != package and any(p.startswith("_") for p in dotted.split(".")[1:]):
                    found.append(f"{where}:{line}: {package} uses the private {dotted}")
    return found


def test_the_declared_dependencies_have_no_cycle():
    graph = declared()
    assert len(graph) >= 10, sorted(graph)
    for name in graph:
        closure(graph, name)        # raises with the cycle's path


def test_every_import_points_down_and_none_into_a_private_name():
    graph = declared()
    problems = violations(graph, {p: sources(p) for p in graph})
    assert not problems, "\n".join(problems)


def test_library_packages_hold_no_node_and_no_argparse():
    """A package without console scripts is a library: no rclpy Node subclass, no argparse."""
    for package in declared():
        setup = (SRC / package / "setup.py").read_text()
        if "console_scripts': []" not in setup.replace('"', "'"):
            continue
        for path in sources(package):
            for line, module, names in imports(path):
                assert module != "argparse", f"{path}:{line}: argparse in library {package}"
                assert not (module == "rclpy.node" and "Node" in names), \
                    f"{path}:{line}: a node in library {package}"


# ------------------------------------------------------------ the checks fail
def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("package, text, expected", [
    ("furuta_sim", "from furuta_cli.output import CliError\n", "not below it"),
    ("furuta_sim", "import furuta_cli.cli\n", "not below it"),
    ("furuta_cli", "from furuta_sim.plant import _rk4\n", "private _rk4"),
    ("furuta_cli", "from furuta_sim._impl import x\n", "private _impl"),
    ("furuta_cli", "import furuta_sim.plant\nfuruta_sim.plant._rk4(1)\n",
     "private furuta_sim.plant._rk4"),
])
def test_an_import_up_or_into_a_private_name_is_found(tmp_path, package, text, expected):
    graph = {"furuta_sim": {"furuta_common"}, "furuta_common": set(),
             "furuta_cli": {"furuta_sim"}}
    path = _write(tmp_path, "mod.py", text)
    problems = violations(graph, {package: [path]})
    assert len(problems) == 1 and expected in problems[0], problems


def test_imports_down_and_within_pass(tmp_path):
    graph = {"furuta_sim": {"furuta_common"}, "furuta_common": set(),
             "furuta_cli": {"furuta_sim"}}
    # Through furuta_sim, furuta_cli is above furuta_common; its own private names are its own.
    path = _write(tmp_path, "mod.py", "from furuta_common.params import ParamTable\n"
                  "from furuta_cli._x import y\n")
    assert violations(graph, {"furuta_cli": [path]}) == []
    assert violations(graph, {"furuta_sim": [_write(
        tmp_path, "ok.py", "from furuta_common.params import ParamTable\n"
        "from furuta_sim.plant import _inside\nimport numpy\n")]}) == []


def test_a_cycle_is_found():
    with pytest.raises(ValueError, match="furuta_a -> furuta_b -> furuta_a"):
        closure({"furuta_a": {"furuta_b"}, "furuta_b": {"furuta_a"}}, "furuta_a")
