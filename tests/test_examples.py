"""The README's Python API tour runs as written."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_the_api_tour_runs(tmp_path: Path) -> None:
    finished = subprocess.run(
        [sys.executable, str(REPO / "examples" / "api_tour.py"), str(tmp_path / "r")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert finished.returncode == 0, finished.stderr
    assert ": ok," in finished.stdout and "planned action at the start" in finished.stdout
    assert "policy return" in finished.stdout and "eval_return_mean" in finished.stdout
