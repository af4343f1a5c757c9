"""The documentation site (mkdocs.yml) builds offline and strictly, with an API page
per subpackage built from the docstrings (issue 18)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


def _nav_pages(nav) -> list[str]:
    out = []
    for item in nav:
        for v in item.values():
            out += _nav_pages(v) if isinstance(v, list) else [v]
    return out


def test_every_subpackage_has_an_api_page_in_the_nav():
    cfg = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    pages = _nav_pages(cfg["nav"])
    for page in pages:
        assert (ROOT / "docs" / page).is_file(), page
    api = "\n".join((ROOT / "docs" / p).read_text() for p in pages if p.startswith("api/"))
    for init in sorted((ROOT / "src" / "reload").glob("*/__init__.py")):
        assert f"::: reload.{init.parent.name}\n" in api, init.parent.name
    for guide in ("semantics.md", "training.md", "planner.md", "rendering.md"):
        assert guide in pages


def test_mkdocs_builds_strictly_offline(tmp_path):
    for mod in ("mkdocs", "mkdocstrings", "mkdocstrings_handlers.python"):
        if importlib.util.find_spec(mod.split(".")[0]) is None or (
                "." in mod and importlib.util.find_spec(mod) is None):
            pytest.skip(f"{mod} is not installed (pip install -e '.[docs]')")
    site = tmp_path / "site"
    res = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                          str(site)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    sim = (site / "api" / "sim" / "index.html").read_text()
    assert 'id="reload.sim.params.SimParams"' in sim  # rendered from the docstrings
    assert "Units are world units and degrees" in sim
    envs = (site / "api" / "envs" / "index.html").read_text()
    assert ":class:" not in envs and 'href="../sim/#reload.sim.params.SimParams"' in envs
    changelog = (site / "changelog" / "index.html").read_text()
    assert "0.2.0" in changelog and "Conformance test" in changelog
