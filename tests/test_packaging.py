"""The installed package holds every module: a non-editable ``pip install .`` (the README's
first command) installs what pyproject.toml's package list names, and nothing else."""

from __future__ import annotations

import tomllib
from pathlib import Path

from setuptools import find_packages

ROOT = Path(__file__).resolve().parents[1]


def test_every_subpackage_is_installed():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    include = config["tool"]["setuptools"]["packages"]["find"]["include"]
    installed = set(find_packages(where=str(ROOT), include=include))
    on_disk = {".".join(p.parent.relative_to(ROOT).parts)
               for top in ("engine", "spectra") for p in (ROOT / top).rglob("__init__.py")}
    assert {"engine.kernels", "engine.output", "engine.tools"} <= on_disk
    assert on_disk <= installed, sorted(on_disk - installed)
    assert not any(p.startswith(("tests", "benchmarks", "examples")) for p in installed)
