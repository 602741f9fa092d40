"""The package layout: every source folder is installed, and the runtime never needs torch."""

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOP = {"models": "mvoformer.models", "export": "mvoformer.export", "runtime": "mvoformer.runtime",
       "cli": "mvoformer.cli"}


def test_every_source_folder_is_a_listed_package():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    found = set()
    for folder, name in TOP.items():
        assert config["package-dir"][name] == folder
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join((name, *rel)))
    assert found == listed


def test_base_dependencies_exclude_torch():
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    names = {d.split(">")[0].split("=")[0].split("<")[0].strip() for d in deps}
    assert names == {"numpy", "onnxruntime", "opencv-python-headless", "typer", "gtsam"}


def test_runtime_imports_without_torch():
    """Import every runtime module (each of the run and batch use cases and the motion sources named) and the
    mvo-run / mvo-eval / mvo-batch CLIs with torch (and Ray, the batch extra) made unimportable."""
    code = """
import importlib, pkgutil, sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('torch', 'onnx', 'onnxscript', 'scipy', 'ray'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import mvoformer.runtime as rt
mods = [m.name for m in pkgutil.walk_packages(rt.__path__, 'mvoformer.runtime.')]
for name in mods + ['mvoformer.cli.common', 'mvoformer.cli.run', 'mvoformer.cli.eval', 'mvoformer.cli.batch']:
    importlib.import_module(name)
assert len(mods) > 20, mods
new = {'camera', 'errors', 'version', 'graph_chain', 'stage', 'odometry', 'motion', 'motion.network',
       'motion.classical', 'motion.two_view', 'run', 'run.options', 'run.plan', 'run.inputs', 'run.outputs',
       'run.loop', 'run.report', 'run.evaluate', 'backend', 'backend.stage', 'backend.window', 'backend.tracks',
       'backend.geometry', 'backend.keyframes', 'viz', 'evaluation.figures',
       'batch', 'batch.driver', 'batch.task', 'batch.ray_engine', 'calibration', 'limits', 'output_paths',
       'onnx_metadata', 'precision', 'motion.binding', 'machine'}
assert {'mvoformer.runtime.' + m for m in new} <= set(mods), sorted(mods)
print(len(mods))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
