"""What a new user reads before running anything: the package metadata and the README (issue 23)."""

import re
import sys
from pathlib import Path

import pytest

from fmcw.datasets import DATASETS

ROOT = Path(__file__).resolve().parents[1]


def _pyproject():
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        tomllib = pytest.importorskip("tomli")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_license_is_an_spdx_string_and_setuptools_can_read_it():
    doc = _pyproject()
    lic = doc["project"]["license"]
    assert isinstance(lic, str) and lic == "MIT"  # PEP 639; the TOML table form is deprecated by setuptools
    need = [r for r in doc["build-system"]["requires"] if r.startswith("setuptools")]
    m = re.match(r"setuptools>=(\d+)", need[0])
    assert m and int(m.group(1)) >= 77  # the first setuptools that reads an SPDX license string


def test_readme_says_where_the_download_cache_is_and_how_it_is_laid_out():
    text = (ROOT / "README.md").read_text()
    fetch = text.index("fmcw data fetch mars")
    near = text[fetch: fetch + 1500]
    assert "$FMCW_CACHE/<dataset>/" in near and "~/.cache/fmcw" in near
    for ds in DATASETS.values():  # each registered dataset's folder in the cache
        assert f"{ds.folder}/" in near, ds.folder
    assert "sim-<hash>/" in near
