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


# ----------------------------------------------------------------- the README
README = ROOT / "README.md"
README_MAX_BYTES = 12_000  # user documentation; figures live in docs/results.md (issue #32)


def test_the_readme_is_user_documentation_of_at_most_12000_bytes():
    text = README.read_text()
    assert len(text.encode()) <= README_MAX_BYTES, len(text.encode())
    for heading in ("## Install", "## Quickstart", "## Commands", "## Policies",
                    "## Citation"):
        assert f"\n{heading}\n" in text, heading
    # it links the manual's pages that took its figures, timings and caveats
    for page in ("docs/results.md", "docs/development.md", "docs/quickstart.md"):
        assert f"]({page})" in text and (ROOT / page).is_file(), page
    cfg = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    for page in ("quickstart.md", "results.md", "development.md"):
        assert page in _nav_pages(cfg["nav"]), page


def test_the_readme_cites_the_package_version_and_its_commands_are_short():
    import re

    import reload

    text = README.read_text()
    assert re.findall(r"version = \{([^}]*)\}", text) == [reload.__version__]
    # an example command that evaluates or records says how many episodes (the
    # default, 1000, takes minutes for the planner)
    for line in re.findall(r"reload (?:evaluate|record)[^\n`|]*", text):
        assert "--episodes" in line, line


def test_the_committed_report_is_of_this_version():
    # docs/report/ is the full `reload reproduce` run the README links; it must be
    # regenerated for each release (issue #32 item 4)
    import re

    import reload

    text = (ROOT / "docs" / "report" / "report.md").read_text()
    made = re.search(r"by `reload reproduce( --quick)?` \(reload ([^)\s]+)\)", text)
    assert made, "the report does not say which reload made it"
    assert made.group(1) is None, "docs/report/ is a --quick run"
    assert made.group(2) == reload.__version__, (
        f"docs/report/ was made by reload {made.group(2)}, the package is "
        f"{reload.__version__}: rerun `reload reproduce --out DIR` and commit its report")
