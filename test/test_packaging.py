"""Packaging contract: what colcon, ``ros2 run`` and ``ros2 launch`` rely on.

The executables are read from setup.py's ``EXECUTABLES`` (by parsing, not importing), so the
checks follow the package as it grows. The colcon tests build a clean copy of the repository
(git-tracked plus untracked, non-ignored files) in a temporary workspace; nothing is written
into the checkout.
"""

import ast
import configparser
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "robust_pid_control"
INSTALL_SCRIPTS_DIR = f"$base/lib/{PACKAGE}"
COLCON = Path(sys.executable).with_name("colcon")

# Import name -> (rosdep key in package.xml, pip distribution in setup.py or None for ROS packages).
# ROS packages found in the ament index need no entry: their rosdep key is their own name.
KNOWN_IMPORTS = {
    "numpy": ("python3-numpy", "numpy"),
    "numba": ("python3-numba", "numba"),
    "llvmlite": ("python3-numba", "numba"),     # numba's own dependency (the Pinocchio shim loads with it)
    "yaml": ("python3-yaml", "pyyaml"),
    "matplotlib": ("python3-matplotlib", "matplotlib"),
    "mcap": ("python3-mcap-pip", "mcap"),
    "mcap_ros2": ("python3-mcap-ros2-support-pip", "mcap-ros2-support"),
    "zstandard": ("python3-zstandard", "zstandard"),
    "lz4": ("python3-lz4", "lz4"),
    "setuptools": ("python3-setuptools", "setuptools"),
    "launch": ("launch", None),
    "launch_ros": ("launch_ros", None),
    "pytest": ("python3-pytest", "pytest"),
    "hypothesis": ("python3-hypothesis", "hypothesis"),
    "rosbags": ("python3-rosbags-pip", "rosbags"),
    "catkin_pkg": ("python3-catkin-pkg", "catkin_pkg"),
    "pinocchio": ("pinocchio", "pin"),
    "PIL": ("python3-pil", "pillow"),       # render's text corner; matplotlib needs it anyway
}
# Optional dependencies: {module: setup.py extra}. Only the feature that needs one imports it, and
# says how to install it when it is missing (sweep: pyarrow; sweep --ray: ray); neither has a
# rosdep key (no Debian package), so package.xml does not name them. MuJoCo (plant.engine: mujoco)
# and imageio (--render) likewise.
OPTIONAL_IMPORTS = {"pyarrow": "sweep", "ray": "ray", "mujoco": "mujoco", "imageio": "render"}


def declared_executables():
    """setup.py's ``EXECUTABLES`` literal, read with ``ast`` so collection never runs setup()."""
    tree = ast.parse((REPO / "setup.py").read_text(), filename="setup.py")
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(target, ast.Name) and target.id == "EXECUTABLES" for target in node.targets
        ):
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py defines no EXECUTABLES dict")


EXECUTABLES = declared_executables()


def repo_files():
    """Relative paths of the files a clean clone plus the working tree's new files would hold."""
    listing = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=REPO, capture_output=True, check=True,
    ).stdout.decode()
    return sorted(path for path in listing.split("\0") if path and (REPO / path).is_file())


def normalized(distribution):
    return re.sub(r"[-_.]+", "-", distribution).lower()


def requirement_names(requirements):
    return {normalized(re.split(r"[\s<>=!~;\[]", requirement, maxsplit=1)[0])
            for requirement in requirements}


def imported_top_level_names(paths):
    """``{top-level module: first file importing it}`` for absolute imports in ``paths``."""
    names = {}
    for path in paths:
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules = [node.module]
            else:
                continue
            for module in modules:
                names.setdefault(module.split(".")[0], path.relative_to(REPO))
    return names


def third_party_imports(paths):
    """Imports that are neither the standard library, this package, nor a sibling test module."""
    local = {Path(path).stem for path in paths}
    return {name: where for name, where in imported_top_level_names(paths).items()
            if name not in sys.stdlib_module_names and name != PACKAGE and name not in local}


def ros_packages_in_index():
    from ament_index_python.packages import get_packages_with_prefixes

    return set(get_packages_with_prefixes())


def missing_dependencies(imports, declared, pip_declared=None):
    """Problems with ``imports`` against the rosdep keys (and pip names) that are declared."""
    ros_packages = ros_packages_in_index()
    problems = []
    for name, where in sorted(imports.items()):
        if name in KNOWN_IMPORTS:
            key, pip_name = KNOWN_IMPORTS[name]
        elif name in ros_packages:
            key, pip_name = name, None
        else:
            problems.append(f"{where} imports {name!r}: no rosdep key known; declare it in "
                            "package.xml and map it in KNOWN_IMPORTS")
            continue
        if key not in declared:
            problems.append(f"{where} imports {name!r} but package.xml does not declare {key!r}")
        if pip_declared is not None and pip_name and normalized(pip_name) not in pip_declared:
            problems.append(f"{where} imports {name!r} but setup.py does not require {pip_name!r}")
    return problems


@pytest.fixture(scope="module")
def manifest():
    return parse_package(str(REPO / "package.xml"))


@pytest.fixture(scope="module")
def setup_kwargs():
    """The keyword arguments setup.py passes to ``setup()``, evaluated in the repository."""
    probe = (
        "import json, runpy, setuptools\n"
        "captured = {}\n"
        "setuptools.setup = lambda **kwargs: captured.update(kwargs)\n"
        "runpy.run_path('setup.py', run_name='__main__')\n"
        "print(json.dumps(captured, default=repr))\n"
    )
    result = subprocess.run([sys.executable, "-c", probe], cwd=REPO, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


# --- package.xml -------------------------------------------------------------------------------

def test_package_xml_is_format_3_with_build_type_ament_python(manifest):
    manifest.validate()
    assert manifest.package_format == 3
    assert manifest.name == PACKAGE
    assert manifest.get_build_type() == "ament_python"
    assert "ament_python" in {dep.name for dep in manifest.buildtool_depends}


def test_package_xml_and_setup_py_agree_on_name_and_version(manifest, setup_kwargs):
    assert setup_kwargs["name"] == manifest.name
    assert setup_kwargs["version"] == manifest.version


def test_package_xml_exec_depends_cover_what_the_installed_code_imports(manifest, setup_kwargs):
    sources = [*sorted((REPO / PACKAGE).rglob("*.py")), *sorted((REPO / "launch").glob("*.py"))]
    declared = {dep.name for dep in manifest.exec_depends}
    pip_declared = requirement_names(setup_kwargs.get("install_requires", []))
    imports = third_party_imports(sources)
    problems = missing_dependencies({k: v for k, v in imports.items() if k not in OPTIONAL_IMPORTS},
                                    declared, pip_declared)
    extras = setup_kwargs.get("extras_require", {})
    problems += [f"{where} imports optional {name!r}: setup.py's extra {OPTIONAL_IMPORTS[name]!r} must require it"
                 for name, where in imports.items() if name in OPTIONAL_IMPORTS
                 and normalized(name) not in requirement_names(extras.get(OPTIONAL_IMPORTS[name], []))]
    assert not problems, "\n".join(problems)


def test_package_xml_declares_what_the_tests_import(manifest, setup_kwargs):
    sources = sorted((REPO / "test").rglob("*.py"))
    declared = {dep.name for dep in [*manifest.exec_depends, *manifest.test_depends]}
    pip_declared = requirement_names([*setup_kwargs.get("install_requires", []),
                                      *setup_kwargs.get("extras_require", {}).get("test", [])])
    imports = third_party_imports(sources)
    problems = missing_dependencies({k: v for k, v in imports.items() if k not in OPTIONAL_IMPORTS},
                                    declared, pip_declared)
    problems += [f"{where} imports optional {name!r}: setup.py's test extra must require it"
                 for name, where in imports.items()
                 if name in OPTIONAL_IMPORTS and normalized(name) not in pip_declared]
    assert not problems, "\n".join(problems)


def test_package_xml_declares_the_core_ros_runtime(manifest):
    declared = {dep.name for dep in manifest.exec_depends}
    expected = {"rclpy", "std_msgs", "sensor_msgs", "trajectory_msgs", "rosgraph_msgs", "std_srvs",
                "ament_index_python"}
    assert expected <= declared


# --- setup.py / setup.cfg ----------------------------------------------------------------------

def test_setup_cfg_installs_scripts_where_ros2_run_looks_with_underscore_keys():
    text = (REPO / "setup.cfg").read_text()
    config = configparser.ConfigParser()
    config.read_string(text)
    assert config.get("develop", "script_dir") == INSTALL_SCRIPTS_DIR
    assert config.get("install", "install_scripts") == INSTALL_SCRIPTS_DIR
    # setuptools deprecates (and will reject) the dash-separated spellings.
    dashed = [key for section in config.sections() for key in config[section] if "-" in key]
    assert dashed == []


def test_setup_py_console_scripts_are_exactly_the_executables(setup_kwargs):
    scripts = setup_kwargs["entry_points"]["console_scripts"]
    assert sorted(scripts) == sorted(f"{name} = {target}" for name, target in EXECUTABLES.items())


def test_setup_py_installs_the_ament_marker_manifest_config_and_launch(setup_kwargs):
    installed = {}
    for destination, sources in setup_kwargs["data_files"]:
        for source in sources:
            installed[source] = destination
    assert (REPO / "resource" / PACKAGE).is_file()
    assert installed.get(f"resource/{PACKAGE}") == "share/ament_index/resource_index/packages"
    assert installed.get("package.xml") == f"share/{PACKAGE}"
    destinations = {destination for destination, _ in setup_kwargs["data_files"]}
    assert {f"share/{PACKAGE}/config", f"share/{PACKAGE}/launch"} <= destinations
    for folder in ("config", "launch", "urdf"):      # each file under its own folder (config/robots/<robot>/)
        tracked = {path for path in repo_files() if path.startswith(f"{folder}/")}
        not_installed = {path for path in tracked
                         if installed.get(path) != f"share/{PACKAGE}/{Path(path).parent.as_posix()}"}
        assert not_installed == set(), f"files in {folder}/ that setup.py does not install"


def test_setup_py_excludes_tests_and_benchmarks_from_the_packages(setup_kwargs):
    packages = setup_kwargs["packages"]
    assert PACKAGE in packages
    assert [p for p in packages if p.split(".")[0] in {"test", "bench"}] == []


@pytest.mark.parametrize("name", sorted(EXECUTABLES))
def test_entry_point_resolves_to_an_importable_function(name):
    module_name, _, function_name = EXECUTABLES[name].partition(":")
    assert module_name.startswith(f"{PACKAGE}.") and function_name, (
        f"{name}: entry point {EXECUTABLES[name]!r} is not '{PACKAGE}.<module>:<function>'")
    import importlib

    module = importlib.import_module(module_name)
    assert callable(getattr(module, function_name, None)), f"{module_name} has no {function_name}()"


# --- colcon ------------------------------------------------------------------------------------

def colcon_environment(workspace):
    env = dict(os.environ)
    env["COLCON_HOME"] = str(workspace / "colcon_home")  # no user defaults or mixins
    for name in ("COLCON_DEFAULTS_FILE", "COLCON_LOG_PATH"):
        env.pop(name, None)
    return env


def run_colcon(workspace, *args, timeout=120):
    assert COLCON.is_file(), f"colcon is not installed next to {sys.executable}"
    return subprocess.run([str(COLCON), "--log-base", str(workspace / "log"), *args],
                          cwd=workspace, env=colcon_environment(workspace), capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A colcon workspace whose ``src/robust_pid_control`` is a clean copy of the checkout."""
    root = tmp_path_factory.mktemp("colcon_ws")
    source = root / "src" / PACKAGE
    for relative in repo_files():
        target = source / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / relative, target)
    return root


@pytest.fixture(scope="module")
def installed(workspace):
    """``colcon build`` of the workspace; returns the package's install prefix."""
    result = run_colcon(workspace, "build", "--base-paths", str(workspace / "src"),
                        "--build-base", str(workspace / "build"),
                        "--install-base", str(workspace / "install"))
    assert result.returncode == 0, f"colcon build failed:\n{result.stdout}\n{result.stderr}"
    return workspace / "install" / PACKAGE


@pytest.fixture(scope="module")
def sourced_env(workspace, installed):
    """The environment after ``. install/setup.sh``, as a user would have before ``ros2 run``."""
    result = subprocess.run(["bash", "-c", '. "$1/setup.sh" && env -0', "bash",
                             str(workspace / "install")],
                            env=colcon_environment(workspace), capture_output=True, timeout=60)
    assert result.returncode == 0, result.stderr.decode()
    env = dict(entry.split("=", 1) for entry in result.stdout.decode().split("\0") if "=" in entry)
    assert str(installed) in env["AMENT_PREFIX_PATH"].split(os.pathsep)
    return env


def test_colcon_identifies_the_package_as_ros_ament_python(workspace):
    result = run_colcon(workspace, "list", "--base-paths", str(workspace / "src"))
    assert result.returncode == 0, result.stderr
    rows = [line.split("\t") for line in result.stdout.splitlines() if line.strip()]
    assert [(row[0], row[-1]) for row in rows] == [(PACKAGE, "(ros.ament_python)")]


def test_colcon_build_installs_the_ament_index_marker_and_manifest(installed):
    assert (installed / "share/ament_index/resource_index/packages" / PACKAGE).is_file()
    assert (installed / "share" / PACKAGE / "package.xml").read_text() == (
        REPO / "package.xml").read_text()


def test_colcon_build_installs_config_and_launch_files(installed):
    for folder in ("config", "launch"):
        assert (installed / "share" / PACKAGE / folder).is_dir()
        for relative in repo_files():
            if relative.startswith(f"{folder}/"):
                assert (installed / "share" / PACKAGE / relative).is_file(), relative


@pytest.mark.parametrize("name", sorted(EXECUTABLES))
def test_colcon_build_installs_executable_where_ros2_run_looks(installed, name):
    executable = installed / "lib" / PACKAGE / name
    assert executable.is_file()
    assert os.access(executable, os.X_OK)


def test_sourced_workspace_resolves_the_package_to_the_install_prefix(installed, sourced_env):
    probe = (
        "import json, robust_pid_control\n"
        "from ament_index_python.packages import get_package_prefix, get_package_share_directory\n"
        "print(json.dumps([get_package_prefix('robust_pid_control'),\n"
        "                  get_package_share_directory('robust_pid_control'),\n"
        "                  robust_pid_control.__file__]))\n"
    )
    result = subprocess.run([sys.executable, "-c", probe], env=sourced_env, cwd=installed,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    prefix, share, module_file = json.loads(result.stdout)
    assert Path(prefix) == installed
    assert Path(share) == installed / "share" / PACKAGE
    # The installed code runs, not the checkout behind the editable install.
    assert Path(module_file).is_relative_to(installed)


@pytest.mark.parametrize("name", sorted(EXECUTABLES))
def test_installed_executables_start_with_help(installed, sourced_env, name):
    result = subprocess.run([str(installed / "lib" / PACKAGE / name), "--help"], env=sourced_env,
                            cwd=installed, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, f"{name} --help exited {result.returncode}:\n{result.stderr}"
    assert "usage" in result.stdout.lower(), result.stdout
    assert "Traceback" not in result.stderr


# --- architecture: the control laws do not depend on ROS ---------------------------------------

CORE = REPO / PACKAGE / "core"


def core_modules():
    modules = []
    for path in sorted(CORE.rglob("*.py")):
        parts = path.relative_to(REPO).with_suffix("").parts
        modules.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return modules


def test_core_sources_never_import_rclpy():
    sources = sorted(CORE.rglob("*.py"))
    assert sources, f"{CORE.relative_to(REPO)} holds no Python modules"
    offenders = [str(path.relative_to(REPO)) for path in sources
                 if "rclpy" in imported_top_level_names([path])]
    assert offenders == []


def test_core_modules_import_with_rclpy_unavailable():
    modules = core_modules()
    assert modules, f"{CORE.relative_to(REPO)} holds no Python modules"
    probe = (
        "import importlib, json, sys\n"
        "class BlockRclpy:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'rclpy' or name.startswith('rclpy.'):\n"
        "            raise ImportError(f'{name} is blocked: core must not need ROS')\n"
        "        return None\n"
        "sys.meta_path.insert(0, BlockRclpy())\n"
        "failures = {}\n"
        "for module in json.loads(sys.argv[1]):\n"
        "    try:\n"
        "        importlib.import_module(module)\n"
        "    except Exception as error:\n"
        "        failures[module] = f'{type(error).__name__}: {error}'\n"
        "print(json.dumps({'failures': failures,\n"
        "                  'rclpy_loaded': any(m.split('.')[0] == 'rclpy' for m in sys.modules)}))\n"
    )
    result = subprocess.run([sys.executable, "-c", probe, json.dumps(modules)], cwd=REPO,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report == {"failures": {}, "rclpy_loaded": False}
