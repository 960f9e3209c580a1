"""The docs stand alone: every link resolves, nothing points outside the repository, every
page is in the navigation, and every public name is on an API page.

The links are read from the Markdown sources (README.md and docs/*.md): a relative link must
name a file of the repository and, with ``#anchor``, a heading of that page (by the slug
mkdocs gives it); an absolute link must be http(s). The public names are each public
module's ``__all__``, or, for a module without one, every name it defines without a leading
underscore; each must be rendered by a ``::: module.name`` directive of an API page.
"""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md"))
SOURCES = [ROOT / "README.md", *PAGES]

#: The modules whose names make the public API.
PUBLIC_MODULES = (
    "crnsim",
    "crnsim.fusion",
    "crnsim.model",
    "crnsim.model.presets",
    *(f"crnsim.model.{family}" for family in ("targets", "layout", "sensing", "noise", "filter")),
    *(f"crnsim.model.{family}" for family in ("association", "fusion", "capacity", "channel")),
    "crnsim.policies",
    "crnsim.experiments",
    "crnsim.experiments.sweep",
    "crnsim.experiments.sweep_figures",
    "crnsim.experiments.compare",
    "crnsim.tables",
    "crnsim.plots",
    "crnsim.linestyles",
    "crnsim.paper.figures",
    "crnsim.paper.track_figure",
    "crnsim.paper.claims",
    "crnsim.animation",
    "crnsim.envs",
)

#: Files users do not have, and what must never be cited.
OUTSIDE = re.compile(r"\bMODEL\.md\b|\bEXTENSIONS\.md\b|\bshared/|\bissue \d+|\bissues? #\d+")

LINK = re.compile(r"(?<!!)\[(?P<text>[^\]\n]*)\]\((?P<target>[^)\s]+)(?:\s+\"[^\"]*\")?\)")
IMAGE = re.compile(r"!\[[^\]\n]*\]\((?P<target>[^)\s]+)\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
HEADING = re.compile(r"^(#{1,6})\s+(?P<title>.+?)\s*#*\s*$", re.M)
DIRECTIVE = re.compile(r"^:::\s+(?P<name>[\w.]+)\s*$", re.M)


def public_names(module: str) -> list[str]:
    """``module.__all__``, or every top-level name its source defines without ``_``."""
    mod = importlib.import_module(module)
    if hasattr(mod, "__all__"):
        return list(mod.__all__)
    tree = ast.parse(Path(str(mod.__file__)).read_text())
    names: list[str] = []
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.append(node.name)
        elif isinstance(node, ast.Assign):
            names += [t.id for t in node.targets if isinstance(t, ast.Name)]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.append(node.target.id)
    return [n for n in names if not n.startswith("_")]


def prose(path: Path) -> str:
    """A page without its fenced code blocks (links in code are not links)."""
    return FENCE.sub("", path.read_text())


def slug(title: str) -> str:
    """The anchor mkdocs (Python-Markdown's toc) gives a heading."""
    text = re.sub(r"`([^`]*)`", r"\1", title)
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", text)
    text = re.sub(r"<[^>]+>", "", text)
    text = re.sub(r"[^\w\s-]", "", text.lower()).strip()
    return re.sub(r"[-\s]+", "-", text)


def anchors(path: Path) -> set[str]:
    """Every heading anchor of a page, with mkdocs' ``_1``, ``_2`` for repeated titles."""
    seen: dict[str, int] = {}
    out = set()
    for m in HEADING.finditer(prose(path)):
        s = slug(m.group("title"))
        n = seen.get(s, 0)
        seen[s] = n + 1
        out.add(s if n == 0 else f"{s}_{n}")
    # mkdocstrings anchors each rendered object by its identifier, and its members below it.
    for m in DIRECTIVE.finditer(path.read_text()):
        name = m.group("name")
        out.add(name)
        mod, _, attr = name.rpartition(".")
        obj = getattr(importlib.import_module(mod), attr, None)
        if isinstance(obj, type):
            out.update(f"{name}.{k}" for k in vars(obj) if not k.startswith("_"))
    return out


def links(path: Path) -> list[str]:
    text = prose(path)
    return [m.group("target") for m in LINK.finditer(text)] + [
        m.group("target") for m in IMAGE.finditer(text)
    ]


def link_problem(page: Path, target: str) -> str | None:
    """What is wrong with a link of ``page`` (None if it resolves)."""
    if re.match(r"^[a-z][a-z0-9+.-]*:", target):
        return None if target.startswith(("https://", "http://")) else "not an http(s) URL"
    file, _, anchor = target.partition("#")
    dest = (page.parent / file).resolve() if file else page
    try:
        dest.relative_to(ROOT)
    except ValueError:
        return "points outside the repository"
    if not dest.exists():
        return "no such file"
    if anchor and dest.suffix == ".md" and anchor not in anchors(dest):
        return f"no heading #{anchor} in {dest.name}"
    return None


def test_a_link_problem_is_found():
    """The checker itself: a missing file, a missing anchor, a file outside the repository
    and a non-http scheme are each reported; a good link and anchor are not."""
    page = DOCS / "index.md"
    assert link_problem(page, "model.md") is None
    assert link_problem(page, "policies.md#gospa") is None
    assert link_problem(page, "api-policies.md#crnsim.policies.View") is None
    assert link_problem(page, "api.md#crnsim.policies.View").startswith("no heading")
    assert link_problem(page, "https://example.org/x") is None
    assert link_problem(page, "nothere.md") == "no such file"
    assert link_problem(page, "model.md#nothere").startswith("no heading")
    assert link_problem(page, "../../shared/MODEL.md") == "points outside the repository"
    assert link_problem(page, "file:///etc/passwd") == "not an http(s) URL"
    assert slug("`aoi`: track-sensitive AoI (C = 5)") == "aoi-track-sensitive-aoi-c-5"


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.name)
def test_every_link_resolves(path: Path):
    bad = [f"{t}: {why}" for t in links(path) if (why := link_problem(path, t))]
    assert not bad, f"{path.name}: " + "; ".join(bad)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.name)
def test_no_reference_outside_the_project(path: Path):
    """Users have neither the project's specification files nor its issue tracker."""
    hits = [m.group(0) for m in OUTSIDE.finditer(path.read_text())]
    assert not hits, f"{path.name} cites {sorted(set(hits))}"


def test_the_code_cites_no_file_outside_the_project():
    """Doc strings render on the API pages: they must not cite the specification files."""
    hits = []
    for py in sorted((ROOT / "src" / "crnsim").rglob("*.py")):
        for i, line in enumerate(py.read_text().splitlines(), 1):
            if re.search(r"\bMODEL\.md\b|\bEXTENSIONS\.md\b|\bshared/", line):
                hits.append(f"{py.relative_to(ROOT)}:{i}")
    assert not hits, hits


def mkdocs_config() -> dict:
    yaml = pytest.importorskip("yaml", reason="PyYAML reads mkdocs.yml")
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text())


def nav_files(nav: object) -> list[str]:
    if isinstance(nav, str):
        return [nav]
    if isinstance(nav, list):
        return [f for item in nav for f in nav_files(item)]
    if isinstance(nav, dict):
        return [f for v in nav.values() for f in nav_files(v)]
    return []


def test_every_page_is_in_the_navigation():
    config = mkdocs_config()
    listed = nav_files(config["nav"])
    assert sorted(listed) == sorted(p.name for p in PAGES), (
        f"not in mkdocs.yml's nav: {sorted({p.name for p in PAGES} - set(listed))}; "
        f"listed but missing: {sorted(set(listed) - {p.name for p in PAGES})}"
    )


def api_pages(config: dict) -> list[Path]:
    for item in config["nav"]:
        if isinstance(item, dict) and "API reference" in item:
            return [DOCS / f for f in nav_files(item["API reference"])]
    raise AssertionError("mkdocs.yml's nav has no 'API reference' section")


def test_every_public_name_is_on_an_api_page():
    config = mkdocs_config()
    rendered = {
        m.group("name") for p in api_pages(config) for m in DIRECTIVE.finditer(p.read_text())
    }
    missing = []
    for mod in PUBLIC_MODULES:
        for name in public_names(mod):
            obj = getattr(importlib.import_module(mod), name)
            # A lazily loaded name (crnsim.envs.NodeSelectionEnv) is rendered where it lives.
            home = f"{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', '')}"
            if f"{mod}.{name}" not in rendered and home not in rendered:
                missing.append(f"{mod}.{name}")
    assert not missing, f"public names missing from the API pages: {missing}"
    for name in sorted(rendered):  # and every directive names a real object
        mod, _, attr = name.rpartition(".")
        assert hasattr(importlib.import_module(mod), attr), f"API page renders no object {name}"


def test_the_api_pages_use_the_numpy_style_and_fail_on_a_bad_reference():
    config = mkdocs_config()
    assert config["strict"] is True
    (plugin,) = [p for p in config["plugins"] if isinstance(p, dict) and "mkdocstrings" in p]
    options = plugin["mkdocstrings"]["handlers"]["python"]["options"]
    assert options["docstring_style"] == "numpy"
    assert any("sphinx_roles" in str(e) for e in options["extensions"])
    for page in api_pages(config):
        assert "docstring_style: null" not in page.read_text(), page.name


def test_sphinx_roles_become_cross_references():
    """The griffe extension of the API pages resolves roles as Sphinx does; a name it
    cannot resolve stays a required cross-reference (so --strict fails on it)."""
    griffe = pytest.importorskip("griffe", reason="the docs extra is not installed")
    import sys

    sys.path.insert(0, str(ROOT / "tools"))
    try:
        from sphinx_roles import rewrite
    finally:
        sys.path.remove(str(ROOT / "tools"))
    pkg = griffe.load("crnsim", search_paths=[str(ROOT / "src")])
    owner = pkg["policies.ucb.UCB.validate"]
    out = rewrite(":class:`ConfigError` and :meth:`reset`", owner, pkg)
    assert 'identifier="crnsim.errors.ConfigError"' in out
    assert 'identifier="crnsim.policies.ucb.UCB.reset"' in out and "optional" in out
    short = rewrite(":class:`~crnsim.policies.View`", owner, pkg)
    assert 'identifier="crnsim.policies.base.View"' in short and "<code>View</code>" in short
    assert rewrite(":class:`matplotlib.figure.Figure`", owner, pkg) == "`matplotlib.figure.Figure`"
    assert rewrite(":func:`nonexistent`", owner, pkg) == "[`nonexistent`][nonexistent]"
    assert rewrite(":func:`crnsim.nope`", owner, pkg) == "[`crnsim.nope`][crnsim.nope]"
