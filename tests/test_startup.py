"""Start-up: the commands that only read files do not load the heavy libraries, and the run
parser's copy of Rerun's script flags stays the same as Rerun's own (speed itself is measured by
`upes-twin bench`, never asserted in a test)."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from upes_twin.cli.run import add_rerun_args

HEAVY = ("rerun", "scipy", "numba", "mujoco", "OpenGL")


def _flags(add) -> list[tuple]:
    parser = argparse.ArgumentParser()
    add(parser)
    return [
        (a.option_strings, a.dest, type(a), a.default, a.type, a.help, a.nargs, a.const)
        for a in parser._actions
    ]


def test_run_takes_exactly_rerun_script_flags():
    rr = pytest.importorskip("rerun")
    assert _flags(add_rerun_args) == _flags(rr.script_add_args)


@pytest.mark.parametrize("argv", [["list"], ["--help"], ["describe", "pid"], ["params"]])
def test_commands_that_read_files_import_no_heavy_library(argv):
    code = (
        "import sys\n"
        "from upes_twin.cli.main import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit:\n"
        "    pass\n"
        f"print([m for m in {HEAVY!r} if m in sys.modules], file=sys.stderr)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == "[]"


def test_a_short_headless_run_loads_no_opengl_and_no_numba(monkeypatch):
    """Nothing the commands do renders through MuJoCo: a run loads no OpenGL backend, even when
    the environment names one (MUJOCO_GL=egl makes `import mujoco` load EGL); a run of at most
    ``INTERPRETED_UP_TO_S`` interprets its kernels and never imports numba."""
    monkeypatch.setenv("MUJOCO_GL", "egl")
    code = (
        "import sys\n"
        "from upes_twin.cli.main import main\n"
        "code = main(['run', 'noload_elbow_260', '--duration', '0.05', '--headless'])\n"
        "print(code, 'OpenGL' in sys.modules, 'mujoco' in sys.modules, 'numba' in sys.modules,\n"
        "      file=sys.stderr)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == "0 False True False"
