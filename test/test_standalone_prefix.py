"""The standalone venv (``make venv``) is a complete ament prefix for this package, laid out as
``colcon build --symlink-install`` would: what ``ros2 run`` and ``ros2 launch`` look for."""

import os
import sys
from pathlib import Path

import pytest
from test_packaging import EXECUTABLES

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "robust_pid_control"
PREFIX = Path(sys.prefix)
# setup.py's data_files globs, per share folder
SHARED_FILES = {"config": "*.yaml", "launch": "*.launch.py", "urdf": "*.urdf",
                **{f"config/robots/{robot.name}": "*.yaml" for robot in sorted((REPO / "config" / "robots").iterdir())}}

pytestmark = pytest.mark.skipif(not (PREFIX / "share" / "ament_index").is_dir(),
                                reason=f"{PREFIX} is not the standalone venv with an ament index (make venv)")



@pytest.mark.parametrize("name", sorted(EXECUTABLES))
def test_every_executable_is_in_lib_package_where_ros2_run_looks(name):
    executable = PREFIX / "lib" / PACKAGE / name
    assert executable.is_file() and os.access(executable, os.X_OK), f"{executable}: run `make venv`"


@pytest.mark.parametrize("folder", sorted(SHARED_FILES))
def test_share_files_are_linked_one_by_one_to_the_checkout(folder):
    directory = PREFIX / "share" / PACKAGE / folder
    assert directory.is_dir() and not directory.is_symlink(), f"{directory}: a real directory (make venv)"
    sources = sorted((REPO / folder).glob(SHARED_FILES[folder]))
    assert sorted(path.name for path in directory.iterdir() if not path.is_dir()) == [path.name for path in sources]
    for source in sources:
        assert (directory / source.name).resolve() == source.resolve()


def test_the_launch_file_is_found_walking_share_without_following_directory_links():
    from ament_index_python.packages import get_package_share_directory

    share = get_package_share_directory(PACKAGE)
    # ros2launch's get_launch_file_paths: os.walk(share) with the default followlinks=False
    found = [name for _root, _dirs, files in os.walk(share) for name in files if name.endswith(".launch.py")]
    assert found == ["experiment.launch.py"]
