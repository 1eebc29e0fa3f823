"""The ament flake8 linter over the package (as ``colcon test`` runs it on a build farm)."""

import os
from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest


ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    cwd = os.getcwd()
    os.chdir(ROOT)  # ament_flake8 checks the current directory, as under colcon test
    try:
        rc, errors = main_with_errors(argv=[])
    finally:
        os.chdir(cwd)
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
