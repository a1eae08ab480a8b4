"""Build hook only (metadata is in pyproject.toml): copy the benchmark scenes
(``missions/scenes/*/scene.yaml``) into the ``mapping`` package as ``mapping/scene_files`` so a
non-editable install (a wheel, the docker image) serves scene1-3 like a checkout does."""
import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class build_py_with_scenes(build_py):
    def run(self):
        super().run()
        src = Path(__file__).resolve().parent / "missions" / "scenes"
        dst = Path(self.build_lib) / "mapping" / "scene_files"
        for yaml in sorted(src.glob("*/scene.yaml")):
            target = dst / yaml.parent.name / "scene.yaml"
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(yaml, target)


setup(cmdclass={"build_py": build_py_with_scenes})
