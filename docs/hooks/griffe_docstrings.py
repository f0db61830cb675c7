"""Griffe extension: read the package's docstring conventions the way its readers do.

* reST roles (``:class:`~sa_gym.x.Name```, ``:func:``, ``:mod:``, ``:data:``, ...) are shown
  as inline code (the last name with ``~``, the whole path otherwise);
* a Google-style ``Args:`` entry that documents several parameters at once
  (``seed, n_envs: ...`` or ``guidance / assistance: ...``) becomes one entry per parameter with the shared description, so
  every name is still checked against the signature;
* brackets written side by side in prose (``[--quick] [--out DIR]``, ``[e; -1][e; -1]^T``)
  stay text: Markdown would read them as reference links.
"""

from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const):`(~?)\.?([^`]+)`")
SECTION = re.compile(r"^(\s*)(Args|Arguments|Parameters|Keyword Args|Keyword Arguments|Other Parameters):\s*$")
GROUPED = re.compile(r"^(\s+)([\w*]+(?:\s*[,/]\s*[\w*]+)+)(\s*(?:\([^)]*\))?:(?:\s.*)?)$")


CODE_SPAN = re.compile(r"(`+)(?:.|\n)*?(?<!`)\1(?!`)")
LINK_SHAPE = re.compile(r"\](\s?)\[")


def _escape_link_shapes(text: str) -> str:
    """Escape the ``[`` of ``][`` / ``] [`` outside code spans."""
    out, last = [], 0
    for span in CODE_SPAN.finditer(text):
        out.append(LINK_SHAPE.sub(r"]\1\\[", text[last:span.start()]))
        out.append(span.group(0))
        last = span.end()
    out.append(LINK_SHAPE.sub(r"]\1\\[", text[last:]))
    return "".join(out)


def _role(match: re.Match) -> str:
    target = match.group(2)
    if match.group(1):
        target = target.rsplit(".", 1)[-1]
    return f"``{target}``"


def _split_grouped(text: str) -> str:
    lines = text.split("\n")
    out: list[str] = []
    section_indent: int | None = None
    i = 0
    while i < len(lines):
        line = lines[i]
        head = SECTION.match(line)
        if head:
            section_indent = len(head.group(1))
            out.append(line)
            i += 1
            continue
        if section_indent is not None and line.strip() and len(line) - len(line.lstrip()) <= section_indent:
            section_indent = None
        grouped = GROUPED.match(line) if section_indent is not None else None
        if grouped and len(grouped.group(1)) > section_indent:
            indent = grouped.group(1)
            body = [grouped.group(3)]
            i += 1
            while i < len(lines) and (not lines[i].strip() or len(lines[i]) - len(lines[i].lstrip()) > len(indent)):
                if not lines[i].strip() and (i + 1 >= len(lines) or len(lines[i + 1]) - len(lines[i + 1].lstrip()) <= len(indent)):
                    break
                body.append("\n" + lines[i])
                i += 1
            for name in re.split(r"\s*[,/]\s*", grouped.group(2)):
                out.append(indent + name + "".join(body))
            continue
        out.append(line)
        i += 1
    return "\n".join(out)


class DocstringConventions(griffe.Extension):
    """Rewrite each docstring once, when its object is loaded."""

    def on_instance(self, *, node, obj: griffe.Object, agent, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = _escape_link_shapes(_split_grouped(ROLE.sub(_role, obj.docstring.value)))
