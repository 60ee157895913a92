"""flake8 over the whole repository, with the one configuration in .flake8."""

from pathlib import Path
import subprocess
import sys

REPO_ROOT = Path(__file__).resolve().parent.parent


def test_flake8():
    result = subprocess.run([sys.executable, '-m', 'flake8', '--config', '.flake8', '.'],
                            cwd=REPO_ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f'flake8 found problems:\n{result.stdout}{result.stderr}'
