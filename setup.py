"""Package list for setuptools (metadata lives in pyproject.toml).

The shipped data folders ``data/`` and ``protocols/`` are mapped into the ``hoid``
package as ``hoid._data`` and ``hoid._protocols`` by ``[tool.setuptools.package-dir]``.
They have no ``__init__.py``, so automatic discovery does not see them: every folder in
them is named here as a package of its own, with its data files, so that the backend
ships each file as package data of the folder it lies in (a new sub-folder needs no edit).
"""

from pathlib import Path

from setuptools import find_packages, setup

ROOT = Path(__file__).resolve().parent
#: shipped data: import package -> folder of the repository
DATA_PACKAGES = {"hoid._data": "data", "hoid._protocols": "protocols"}
DATA_FILES = ("*.toml", "*.md")


def _data_packages() -> dict[str, list[str]]:
    out = {}
    for package, folder in DATA_PACKAGES.items():
        top = ROOT / folder
        for path in sorted([top, *(p for p in top.rglob("*") if p.is_dir())]):
            name = ".".join([package, *path.relative_to(top).parts])
            out[name] = [pattern for pattern in DATA_FILES if any(path.glob(pattern))]
    return out


data = _data_packages()
setup(packages=find_packages(include=["hoid*", "analysis*", "experiment*"]) + sorted(data),
      package_data=data)
