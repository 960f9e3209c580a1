"""A griffe extension for the API reference: Sphinx roles become mkdocstrings cross-references.

crnsim's doc strings are numpy style, with numpydoc's Sphinx roles (``:func:`solve```,
``:class:`~crnsim.policies.View```). mkdocstrings renders Markdown, where such a role would
show as raw text. This extension, loaded by ``mkdocs.yml``, rewrites every role of a doc
string once the package is loaded, resolving its name as Sphinx does: in the object that
owns the doc string, then in each enclosing class and module, then from ``crnsim``, then as
a full path. ``~`` shows the last part of the name only.

* A name that resolves to an object of crnsim becomes a cross-reference to it, a link when
  the object is rendered on an API page and plain code otherwise (a private helper).
* A name that resolves to nothing, under ``crnsim`` or without a dot, becomes a
  cross-reference that autorefs cannot resolve, so ``mkdocs build --strict`` fails on it.
* A dotted name of another package (``matplotlib.figure.Figure``, ``os.replace``) stays
  plain code.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:func|meth|class|mod|data|attr|exc|obj|const):`(?P<name>[^`]+)`")


def _lookup(scope: Any, name: str) -> Any:
    """The object ``name`` (dotted) names in ``scope``'s members, or None."""
    obj = scope
    for part in name.split("."):
        try:
            members = obj.final_target.members if obj.is_alias else obj.members
        except Exception:  # an alias griffe cannot resolve
            return None
        if part not in members:
            return None
        obj = members[part]
    return obj


def resolve(owner: Any, name: str, root: Any) -> Any:
    """The object a role in ``owner``'s doc string names, Sphinx's way, or None."""
    scope = owner
    while scope is not None:
        if (found := _lookup(scope, name)) is not None:
            return found
        scope = scope.parent
    if (found := _lookup(root, name)) is not None:
        return found
    head, _, rest = name.partition(".")
    if head == root.name and rest:
        return _lookup(root, rest)
    return None


def _path(obj: Any) -> str:
    """The canonical path of an object (an alias's target), as mkdocstrings registers it."""
    try:
        return str(obj.final_target.path if obj.is_alias else obj.path)
    except Exception:
        return str(obj.path)


def rewrite(text: str, owner: Any, root: Any) -> str:
    """``text`` with every Sphinx role replaced by a cross-reference or plain code."""

    def one(match: re.Match[str]) -> str:
        raw = match["name"].strip()
        short = raw.startswith("~")
        name = raw.lstrip("~").removesuffix("()")
        shown = name.rsplit(".", 1)[-1] if short else name
        found = resolve(owner, name, root)
        if found is not None:
            target = _path(found)
            if not target.startswith(f"{root.name}.") and target != root.name:
                return f"`{shown}`"  # imported from another package
            return f'<autoref identifier="{target}" optional><code>{shown}</code></autoref>'
        if "." not in name or name.split(".")[0] == root.name:
            return f"[`{shown}`][{name}]"  # unresolvable: --strict reports it
        return f"`{shown}`"  # another package's name

    return ROLE.sub(one, text)


class SphinxRoles(griffe.Extension):
    """Rewrites the Sphinx roles of every doc string of the loaded package."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        seen: set[int] = set()

        def visit(obj: Any) -> None:
            if obj.is_alias or id(obj) in seen:
                return
            seen.add(id(obj))
            if obj.docstring is not None and ":" in obj.docstring.value:
                obj.docstring.value = rewrite(obj.docstring.value, obj, pkg)
            for member in list(obj.members.values()):
                visit(member)

        visit(pkg)
