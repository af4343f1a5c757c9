"""What a built wheel ships (issue 18): the typing marker, the licence, the
package data; and the citation file beside the sources."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    # build from a copy of what the sdist holds, so that no build/ folder (stale files
    # and all) is left in, or read from, the working tree
    src = tmp_path_factory.mktemp("source")
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "src", src / "src",
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    # no build isolation: setuptools is installed already, and CI has no need to fetch it
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                          "--no-build-isolation", "-v", "-w", str(out), str(src)],
                         capture_output=True, text=True, timeout=300)
    if res.returncode != 0 and "No module named" in res.stderr:
        pytest.skip(f"cannot build a wheel here: {res.stderr.strip().splitlines()[-1]}")
    assert res.returncode == 0, res.stderr
    (whl,) = out.glob("reload-*.whl")
    with zipfile.ZipFile(whl) as z:
        names = set(z.namelist())
        (meta,) = (n for n in names if n.endswith(".dist-info/METADATA"))
        return names, z.read(meta).decode(), res.stdout + res.stderr


def test_the_licence_is_an_spdx_expression_and_the_build_warns_of_nothing(wheel):
    # PEP 639: `license = "MIT"`; the TOML table form made setuptools print a
    # SetuptoolsDeprecationWarning on every install (issue #32)
    _, meta, log = wheel
    assert "\nLicense-Expression: MIT\n" in meta, meta[:600]
    assert "DeprecationWarning" not in log, [
        line for line in log.splitlines() if "Deprecat" in line][:5]


def test_the_wheel_ships_py_typed_the_licence_and_the_package_data(wheel):
    wheel, _, _ = wheel
    assert "reload/py.typed" in wheel
    assert "reload/__main__.py" in wheel
    assert any(n.endswith(".dist-info/licenses/LICENSE") or n.endswith(".dist-info/LICENSE")
               for n in wheel), sorted(n for n in wheel if "dist-info" in n)
    for algo in ("sac", "ppo", "dqn"):
        assert f"reload/configs/{algo}.yaml" in wheel
    assert any(n.startswith("reload/pretrained/") and n.endswith(".ckpt") for n in wheel)


def test_licence_and_citation():
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "Copyright (c) 2026 the reload authors" in text
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["license"] == "MIT"
    import reload

    assert cff["version"] == reload.__version__
    thesis = cff["preferred-citation"]
    assert thesis["type"] == "thesis"
    assert thesis["title"] == "ReLOaD: Reinforcement Learning for Active Object Detection"
    assert thesis["institution"]["name"] and thesis["year"] and thesis["authors"]
