"""The engine core stays free of the TUI, the daemon and OpenGL."""

import subprocess
import sys

from conftest import ROOT


def test_engine_import_pulls_in_no_ui_daemon_or_opengl():
    code = (
        "import sys, engine, engine.bvh, engine.motion, engine.kinematics\n"
        "import pkgutil, importlib\n"
        "for m in pkgutil.iter_modules(engine.__path__):\n"
        "    if m.name != 'render': importlib.import_module('engine.' + m.name)\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('textual', 'textual_image', 'watchdog', 'pyrender', 'OpenGL', 'tui', 'daemon', 'rich')]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"engine imported: {out.stdout}"


def test_tui_and_daemon_never_import_each_other():
    for pkg, other in (("tui", "daemon"), ("daemon", "tui")):
        for path in (ROOT / pkg).rglob("*.py"):
            text = path.read_text()
            assert f"import {other}" not in text and f"from {other}" not in text, f"{path} imports {other}"
