"""MkDocs hook: expand ``<!-- modules: PREFIX ... -->`` on an API page into one mkdocstrings
``::: module`` block per module of the package found under the prefixes, so that a module
added to (or removed from) a layer appears on (or leaves) its page without editing the page.

``-PREFIX`` in the list excludes a subpackage that has its own page. Packages are rendered
without members (their ``__init__`` re-exports what the modules document); an object that
the page documents on its own (``::: sa_gym.pkg.mod.Name``) is filtered out of its module's
block so that it is not documented twice.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "sa_gym"
MARKER = re.compile(r"^<!-- modules: (.+?) -->$", re.MULTILINE)
DIRECTIVE = re.compile(r"^::: (\S+)$", re.MULTILINE)


def package_modules() -> list[str]:
    """Every module of ``sa_gym`` (packages by their dotted name), sorted."""
    names = []
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names.append(".".join(parts))
    return sorted(names)


def _under(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def _is_package(module: str) -> bool:
    return (ROOT / module.replace(".", "/") / "__init__.py").is_file()


def expand(markdown: str) -> str:
    """The page with every marker replaced by its ``:::`` blocks."""
    explicit = set(DIRECTIVE.findall(markdown))

    def blocks(match: re.Match) -> str:
        words = match.group(1).split()
        include = [w for w in words if not w.startswith("-")]
        exclude = [w[1:] for w in words if w.startswith("-")]
        out = []
        for module in package_modules():
            if not any(_under(module, p) for p in include) or any(_under(module, p) for p in exclude):
                continue
            if module in explicit:
                continue
            if _is_package(module):
                out.append(f"::: {module}\n    options:\n      members: false\n")
                continue
            hidden = sorted(name.rsplit(".", 1)[1] for name in explicit
                            if name.rsplit(".", 1)[0] == module)
            if hidden:
                filters = ", ".join(['"!^_"'] + [f'"!^{name}$"' for name in hidden])
                out.append(f"::: {module}\n    options:\n      filters: [{filters}]\n")
            else:
                out.append(f"::: {module}\n")
        return "\n".join(out)

    return MARKER.sub(blocks, markdown)


def on_page_markdown(markdown: str, **kwargs) -> str:
    return expand(markdown)
