"""The repository's shape: the library stands alone, the study package
imports it one way, neither package has an import cycle, no project import
hides inside a function, and nothing reaches outside the repository."""
import ast
import shutil
import subprocess
import sys

import grimp
import pytest

from surfpart import paths

PACKAGES = ("surfpart", "surfpart_study")


def _cycles(graph, modules):
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.find_modules_directly_imported_by(v):
            if w not in modules:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for m in sorted(modules):
        if m not in index:
            visit(m)
    return out


@pytest.fixture(scope="module")
def graph():
    return grimp.build_graph(*PACKAGES, include_external_packages=False)


def test_no_import_cycles(graph):
    modules = set(graph.modules)
    assert "surfpart.pipeline" in modules and "surfpart_study.bench.accuracy" in modules
    assert _cycles(graph, modules) == []


def test_cycle_finder_finds_a_cycle():
    """The check above can fail: a two-module loop is found."""
    class G:
        edges = {"a": {"b"}, "b": {"a"}, "c": {"a"}}

        def find_modules_directly_imported_by(self, m):
            return self.edges[m]
    assert _cycles(G(), {"a", "b", "c"}) == [["a", "b"]]


def test_library_imports_nothing_from_the_study_package(graph):
    """The rule import-linter enforces (.importlinter), seen through grimp too."""
    lib = {m for m in graph.modules if m.split(".")[0] == "surfpart"}
    bad = [(m, i) for m in sorted(lib) for i in graph.find_modules_directly_imported_by(m)
           if i.split(".")[0] == "surfpart_study"]
    assert bad == []


@pytest.mark.skipif(shutil.which("lint-imports") is None and not (paths.ROOT / ".venv/bin/lint-imports").exists(),
                    reason="import-linter not installed")
def test_import_linter_contract_kept():
    exe = shutil.which("lint-imports") or str(paths.ROOT / ".venv/bin/lint-imports")
    r = subprocess.run([exe, "--config", str(paths.ROOT / ".importlinter")], cwd=paths.ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 kept, 0 broken" in r.stdout


def _local_project_imports(path):
    tree = ast.parse(path.read_text(), str(path))
    found = []
    for fn in ast.walk(tree):
        if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for node in ast.walk(fn):
            if isinstance(node, ast.ImportFrom):
                mod = node.module or ""
                if node.level or mod.split(".")[0] in PACKAGES:
                    found.append(f"{path.relative_to(paths.ROOT)}:{node.lineno}")
            elif isinstance(node, ast.Import):
                if any(a.name.split(".")[0] in PACKAGES for a in node.names):
                    found.append(f"{path.relative_to(paths.ROOT)}:{node.lineno}")
    return found


def test_no_function_local_project_imports():
    """A project import inside a function is how a cycle hides; every one
    sits at the top of its module."""
    found = []
    for pkg in PACKAGES:
        for f in sorted((paths.ROOT / "harness" / pkg).rglob("*.py")):
            found += _local_project_imports(f)
    assert found == []


def test_local_import_finder_finds_one(tmp_path):
    f = paths.ROOT / "harness" / "surfpart" / "_layout_fixture_tmp.py"
    try:
        f.write_text("def f():\n    from . import errors\n    return errors\n")
        assert _local_project_imports(f) == ["harness/surfpart/_layout_fixture_tmp.py:2"]
    finally:
        f.unlink()


def _tracked_files():
    r = subprocess.run(["git", "ls-files"], cwd=paths.ROOT, capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip("not a git checkout")
    return [paths.ROOT / p for p in r.stdout.split("\n") if p]


def test_nothing_reads_outside_the_repository():
    """A user clones the repository alone: no tracked file refers to a
    folder beside it (the thesis is cited, its tables are in data/thesis)."""
    bad = []
    needles = ("../" + "shared", "SURFPART_" + "SHARED")
    for f in _tracked_files():
        if f.suffix in (".png", ".npy", ".npz", ".ply", ".vtk") or not f.is_file():
            continue
        text = f.read_text(errors="replace")
        bad += [f"{f.relative_to(paths.ROOT)}: {n}" for n in needles if n in text]
    assert bad == []


def test_thesis_data_is_in_the_repository_and_cited():
    from surfpart_study import thesis
    for key, (name, _) in thesis.TABLES.items():
        text = (thesis.DATA / name).read_text()
        assert "van Kooten" in text and "Eindhoven" in text and "2006" in text, name
        comments, rows = thesis.table(key)
        assert rows and all(isinstance(v, float) for v in rows[0].values())
    assert thesis.fact("best_fps_table3") == 46.38
    assert thesis.table("table1")[1][5] == {"hash_size": 6067.0, "avg_fps": 39.76, "unique_grid_cells": 1704.0,
                                            "nonempty_buckets": 1593.0, "collision_pct": 6.51}


def test_one_command_line_entry():
    """`python -m surfpart` and the `surfpart` script are the same parser,
    with the study's commands registered."""
    from surfpart.cli import build_parser
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(sub.choices) >= {"run", "info", "repro", "bench", "golden", "longrun"}
    r = subprocess.run([sys.executable, "-m", "surfpart", "--help"], capture_output=True, text=True,
                       cwd=paths.ROOT, timeout=120)
    assert r.returncode == 0 and "longrun" in r.stdout


# The design card's top level, plus the data, the docs and the scenes; the
# rest are the usual files of a Python/C project.
TOP_LEVEL = {"Makefile", "csrc", "glsl", "harness", "tests", "golden", "scenes", "data", "docs",
             "README.md", "CHANGELOG.md", "pyproject.toml", "requirements.txt"}


def test_top_level_is_the_design_card():
    top = {p.relative_to(paths.ROOT).parts[0] for p in _tracked_files()}
    top = {t for t in top if not t.startswith(".")}
    assert top <= TOP_LEVEL, sorted(top - TOP_LEVEL)
    assert {"Makefile", "csrc", "glsl", "harness", "tests", "golden"} <= top


def _imported_roots(path):
    roots = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and not node.level and node.module:
            roots.add(node.module.split(".")[0])
        elif isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
    return roots


def test_library_tests_need_only_the_library():
    """tests/lib/ guards the library alone: the import rule holds there too
    (its shared helpers tests/*.py included)."""
    files = sorted((paths.ROOT / "tests" / "lib").rglob("*.py")) + sorted((paths.ROOT / "tests").glob("*.py"))
    bad = [str(f.relative_to(paths.ROOT)) for f in files if "surfpart_study" in _imported_roots(f)]
    assert bad == []
    assert "surfpart_study" in _imported_roots(paths.ROOT / "tests" / "study" / "test_layout.py")
