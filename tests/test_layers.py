"""The engine core stays free of the TUI, the daemon and OpenGL."""

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT


def test_engine_import_pulls_in_no_ui_daemon_or_opengl():
    code = (
        "import sys, engine, engine.bvh, engine.motion, engine.kinematics\n"
        "import pkgutil, importlib\n"
        "for m in pkgutil.iter_modules(engine.__path__):\n"
        "    if m.name != 'render': importlib.import_module('engine.' + m.name)\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('textual', 'textual_image', 'watchdog', 'pyrender', "
        "'OpenGL', 'tui', 'daemon', 'rich')]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"engine imported: {out.stdout}"


def test_tui_daemon_and_web_never_import_each_other():
    pairs = [(a, b) for a in ("tui", "daemon", "web") for b in ("tui", "daemon", "web", "avatar") if a != b]
    for pkg, other in pairs:
        for path in (ROOT / pkg).rglob("*.py"):
            text = path.read_text()
            assert f"import {other}" not in text and f"from {other}" not in text, f"{path} imports {other}"


PACKAGES = ("engine", "daemon", "tui", "web", "avatar")


def _import_graph():
    import grimp

    return grimp.build_graph(*PACKAGES, cache_dir=None)


def test_no_import_cycles_between_modules():
    """Every import counts: at the top, inside functions and under TYPE_CHECKING."""
    import numpy as np
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    graph = _import_graph()
    modules = sorted(graph.modules)
    index = {m: i for i, m in enumerate(modules)}
    rows, cols = [], []
    for m in modules:
        for other in graph.find_modules_directly_imported_by(m):
            # a package importing its own submodules (its public face) is not a cycle
            if other in index and not other.startswith(m + "."):
                rows.append(index[m])
                cols.append(index[other])
    adj = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(modules), len(modules)))
    n, labels = connected_components(adj, directed=True, connection="strong")
    cycles = [sorted(m for m in modules if labels[index[m]] == c) for c in range(n)]
    cycles = [c for c in cycles if len(c) > 1]
    assert not cycles, f"import cycles: {cycles}"


def test_no_module_only_re_exports_another():
    """A module (other than a package's __init__) must define something of its own."""
    import ast

    shims = []
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            if path.name in ("__init__.py", "__main__.py"):
                continue
            body = ast.parse(path.read_text()).body
            own = [
                n
                for n in body
                if not isinstance(n, (ast.Import, ast.ImportFrom))
                and not (isinstance(n, ast.Expr) and isinstance(getattr(n, "value", None), ast.Constant))
                and not (isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "__all__" for t in n.targets))
            ]
            if not own:
                shims.append(str(path.relative_to(ROOT)))
    assert not shims, f"modules that only re-export: {shims}"


def test_nothing_below_the_command_line_imports_it():
    graph = _import_graph()
    for pkg in ("engine", "daemon", "tui", "web"):
        for m in graph.find_children(pkg) | {pkg}:
            for sub in {m} | graph.find_descendants(m):
                bad = [o for o in graph.find_modules_directly_imported_by(sub) if o.split(".")[0] == "avatar"]
                assert not bad, f"{sub} imports {bad}"


def _lint_imports(cwd):
    import os

    exe = Path(sys.executable).with_name("lint-imports")
    env = dict(os.environ, PYTHONPATH=str(cwd))
    return subprocess.run([str(exe), "--no-cache"], cwd=cwd, env=env, capture_output=True, text=True, timeout=240)


def test_lint_imports_keeps_every_layer_contract():
    out = _lint_imports(ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    import tomllib

    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    assert f"{len(contracts)} kept, 0 broken" in out.stdout


@pytest.mark.parametrize(
    "where, planted, broken",
    [
        ("daemon/html.py", "import tui.clock  # planted\n", "never import each other"),
        ("web/files.py", "import daemon.html  # planted\n", "never import each other"),
        ("engine/graph/features.py", "import engine.control.paths  # planted\n", "pipeline"),
        ("engine/motion.py", "from avatar import cli  # planted\n", "command line sits"),
    ],
)
def test_lint_imports_fails_on_a_planted_wrong_import(tmp_path, where, planted, broken):
    import shutil

    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    target = tmp_path / where
    target.write_text(planted + target.read_text())
    out = _lint_imports(tmp_path)
    assert out.returncode != 0, out.stdout
    report = " ".join(out.stdout.split())
    assert broken in report.split("Broken contracts", 1)[1], report
