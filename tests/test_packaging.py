"""The wheel installs one top-level package, metricwrap, with metrics/ and agents/ inside it."""

import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parents[1]


def package_dirs() -> set[str]:
    """Every folder with an __init__.py, named as it installs."""
    mapping = {
        "metricwrap": "metricwrap",
        "metrics": "metricwrap.metrics",
        "agents": "metricwrap.agents",
    }
    out = set()
    for top, name in mapping.items():
        for init in (ROOT / top).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / top).parts
            out.add(".".join((name, *rel)))
    return out


def test_every_package_folder_is_listed_in_pyproject():
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    assert package_dirs() == listed


@pytest.mark.slow
def test_wheel_has_only_metricwrap_at_top_level(tmp_path):
    subprocess.run(
        [
            sys.executable,
            "-m",
            "build",
            "--wheel",
            "--no-isolation",
            "--outdir",
            str(tmp_path),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = tmp_path.glob("metricwrap-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not re.match(r"metricwrap-[^/]*\.dist-info/", n)}
    assert tops == {"metricwrap"}
    assert "metricwrap/metrics/catalog.py" in names
    assert "metricwrap/agents/__init__.py" in names
    assert not any(n.startswith(("metrics/", "agents/")) for n in names)


def test_editable_install_maps_the_namespaces():
    import metricwrap.agents
    import metricwrap.metrics

    assert Path(metricwrap.metrics.__file__).parent == ROOT / "metrics"
    assert Path(metricwrap.agents.__file__).parent == ROOT / "agents"
