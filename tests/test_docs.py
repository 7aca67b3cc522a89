"""The user's documentation in docs/: generated parts match the code, links resolve."""

import dataclasses
import re
from pathlib import Path

import pytest

from jaxsph import keys, scenes
from jaxsph.config import Config
from jaxsph.drivers import reference as docs_reference
from jaxsph.drivers import run

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = (
    "conventions.md",
    "equations.md",
    "configuration.md",
    "series.md",
    "accuracy.md",
    "gradients.md",
    "ensembles.md",
    "coexistence.md",
    "performance.md",
)


def test_configuration_page_is_what_the_code_generates():
    committed = (DOCS / "configuration.md").read_text(encoding="utf-8")
    assert committed == docs_reference.configuration_markdown(), (
        "docs/configuration.md is stale: run "
        "python -m jaxsph.drivers.reference docs/configuration.md"
    )


def test_every_key_is_documented_and_no_stale_key_is():
    fields = {f.name for f in dataclasses.fields(Config)}
    scene_keys = set()
    for name in scenes.scene_names():
        scene_keys |= set(scenes.get_scene(name).allowed_keys()) - fields
    assert set(keys.CONFIG_DOCS) == fields
    assert set(keys.SCENE_DOCS) == scene_keys
    assert all(allowed and meaning for allowed, meaning in keys.KEY_DOCS.values())


def test_series_page_names_every_column_of_every_scene():
    text = (DOCS / "series.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"`([A-Za-z_]+)`", text))
    for name in scenes.scene_names():
        missing = set(run.series_columns(name)) - documented
        assert not missing, f"docs/series.md lacks {sorted(missing)} of scene {name}"


@pytest.mark.parametrize("page", PAGES)
def test_page_exists_and_its_relative_links_resolve(page):
    path = DOCS / page
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# ")
    for target in re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", text):
        assert (path.parent / target).exists(), f"{page} links to missing {target}"


def test_readme_links_into_docs_resolve():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    targets = re.findall(r"\]\(([^)#:]+)(?:#[^)]*)?\)", text)
    assert any(t.startswith("docs/") for t in targets)
    for target in targets:
        assert (ROOT / target).exists(), f"README.md links to missing {target}"


def test_equations_page_has_the_sections_the_code_cites():
    text = (DOCS / "equations.md").read_text(encoding="utf-8")
    sections = {int(n) for n in re.findall(r"^## (\d+)\. ", text, flags=re.M)}
    assert sections == set(range(1, 15))


def test_a_mistyped_key_gets_the_closest_known_keys():
    known = keys.KEY_DOCS
    assert keys.suggest("kapa", known)[0] == "kappa"
    assert keys.suggest("N_NGB", known)[0] == "n_ngb"
    assert keys.suggest("zzzzzz", known) == []
    message = keys.unknown_key_message("tend", "3", "scene spinodal", known)
    assert "did you mean t_end" in message and "\n" not in message


#: Files that still cite documents outside the repository and are being rewritten; remove a
#: name from here once its file is clean (the test then keeps it clean).
PENDING: set[str] = set()
OUTSIDE = re.compile(r"shared/|sheet §|physics sheet|sheet open point|issues? #\d")


def test_nothing_refers_to_documents_outside_the_repository():
    tracked = [
        p
        for folder in ("jaxsph", "tests", "benchmarks", "notebooks", "docs", "examples")
        for p in (ROOT / folder).rglob("*")
        if p.suffix in {".py", ".md", ".ipynb", ".toml", ".sh"} and p.is_file()
    ]
    tracked += [ROOT / name for name in ("README.md", "CHANGELOG.md", "pyproject.toml")]
    offenders = {
        str(p.relative_to(ROOT))
        for p in tracked
        if p.name != "test_docs.py" and OUTSIDE.search(p.read_text(encoding="utf-8"))
    }
    assert offenders <= PENDING, sorted(offenders - PENDING)
    assert len(tracked) > 100
