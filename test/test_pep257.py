"""The ament pep257 (docstring) linter over the package."""

from pathlib import Path

from ament_pep257.main import main
import pytest


ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=[str(ROOT / name) for name in ('auv_bangbang', 'sim_node', 'test', 'bench')])
    assert rc == 0, 'Found code style errors / warnings'
