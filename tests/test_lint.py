"""Lint as a test, as ros2/examples does: flake8 (pycodestyle and pyflakes, settings in .flake8)
on every Python file of the packages, the scripts and the tests."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from asim_experiments.harness import ROOT


def test_flake8_is_clean_on_the_whole_tree():
    run = subprocess.run([sys.executable, '-m', 'flake8', 'src', 'scripts', 'tests'], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr


# -- the package structure --------------------------------------------------------------------------

def _imports(path: Path) -> set[str]:
    """Top-level modules a Python file imports (absolute imports only)."""
    import ast
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split('.')[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split('.')[0])
    return out


def _package_sources(package: str):
    return sorted((ROOT / 'src' / package / package).glob('*.py'))


def test_every_package_xml_is_valid_and_declares_the_asim_packages_it_imports():
    import catkin_pkg.package
    for xml in sorted((ROOT / 'src').glob('*/package.xml')):
        package = catkin_pkg.package.parse_package(str(xml))
        package.validate()
        declared = {d.name for d in package.exec_depends + package.build_depends}
        used = set().union(set(), *(_imports(f) for f in _package_sources(package.name)))
        missing = {m for m in used if m.startswith('asim_') and m != package.name} - declared
        assert not missing, f'{package.name} imports {sorted(missing)} without declaring them'


# Mathematics modules: numpy, scipy, pinocchio, solvers and the robot description only.
MATHEMATICS = {
    'asim_interface': ('template', 'design', 'certificate', 'cwc', 'centroidal', 'robot_models'),
    'asim_mpc': ('template_mpc',),
    'asim_wbc': ('feedback_linearization', 'qp_tracker', 'contact_consistent', 'pairing'),
}
ROS = {'rclpy', 'asim_msgs', 'asim_ros', 'sensor_msgs', 'diagnostic_msgs', 'builtin_interfaces', 'std_msgs'}


def test_the_mathematics_modules_import_no_ros():
    for package, modules in MATHEMATICS.items():
        for module in modules:
            path = ROOT / 'src' / package / package / f'{module}.py'
            assert not _imports(path) & ROS, f'{package}.{module} imports {sorted(_imports(path) & ROS)}'


def test_only_tools_and_experiments_import_the_simulator():
    allowed = {'asim_sim', 'asim_viz', 'asim_bag', 'asim_experiments'}
    for xml in sorted((ROOT / 'src').glob('*/package.xml')):
        package = xml.parent.name
        if package in allowed:
            continue
        for f in _package_sources(package):
            assert 'asim_sim' not in _imports(f), f'{f.relative_to(ROOT)} imports the simulator'


def test_no_test_or_script_reaches_into_scripts_through_sys_path():
    for f in sorted([*(ROOT / 'tests').glob('*.py'), *(ROOT / 'scripts').glob('*.py'),
                     *(ROOT / 'src').glob('*/test/*.py')]):
        if f.name == Path(__file__).name:
            continue
        text = f.read_text()
        assert 'sys.path.insert' not in text and 'sys.path.append' not in text, f.relative_to(ROOT)
