"""Every example runs (for a few steps) against the installed public API."""

import runpy
import subprocess
import sys

import numpy as np


def test_custom_task_stack_runs(root):
    module = runpy.run_path(str(root / "examples" / "custom_task_stack.py"))
    result = module["main"](duration=0.1)
    assert result.q.shape == (11, 14)
    assert set(result.errors) == {"R", "k", "posture"}
    assert np.all(np.isfinite(result.qdot))
    assert result.weights["k"].shape == (11, 6, 3)


def test_custom_task_stack_script(root):
    proc = subprocess.run(
        [sys.executable, str(root / "examples" / "custom_task_stack.py"), "--duration", "0.05"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "final |error|" in proc.stdout
