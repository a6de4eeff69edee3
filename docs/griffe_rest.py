"""A griffe extension for the documentation site (not part of the package).

The package's docstrings are plain prose in the reST manner: ``literals``, Sphinx roles
(:func:`simulate`, :class:`Model`, :meth:`~pmill_rs.Model.get`), ``>>>`` doctests and
``::`` literal blocks. mkdocstrings renders docstrings as Markdown, where ``>>>`` would be
a triple block quote and a ``::`` block a paragraph. This extension rewrites each
docstring's text to Markdown when griffe loads it (statically, nothing is imported):

- a role becomes a code span (``~`` keeps the last component, as Sphinx does);
- a ``::`` literal block becomes a fenced block (``pycon`` when it is a doctest);
- a run of ``>>>`` lines with their output becomes a fenced ``pycon`` block, without
  its ``# doctest:`` flags;
- a reST simple table (``===`` rules) stays preformatted, in a fenced block;
- a line with the rest of its block indented under it (a hanging indent, or a term and
  its definition) is dedented, the term (short, or heading a list) in bold;
- a list that follows a paragraph line gets the blank line Markdown needs.

The source files are not changed. mkdocs.yml loads it with
``extensions: [docs/griffe_rest.py]``.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|attr|data|exc|obj|const|term):`(~?)([^`]+)`")
_BULLET = re.compile(r"^\s*(?:[-*+]|\d+[.)])\s+\S")
_DOCTEST_FLAG = re.compile(r"\s*#\s*doctest:.*$")
_TABLE_RULE = re.compile(r"^\s*=+( +=+)+\s*$")


def _role(m: re.Match[str]) -> str:
    tilde, target = m.group(1), m.group(2)
    if "<" in target and target.endswith(">"):  # :func:`title <target>`
        target = target.split("<", 1)[0].strip()
    elif tilde:
        target = target.rsplit(".", 1)[-1]
    return f"`{target}`"


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip(" "))


def _fence(block: list[str], indent: str) -> list[str]:
    """``block`` (lines, common indentation removed) fenced at ``indent``."""
    lang = "pycon" if any(b.lstrip().startswith(">>>") for b in block) else "text"
    return [f"{indent}```{lang}", *(f"{indent}{b}" if b else "" for b in block), f"{indent}```"]


def to_markdown(text: str) -> str:
    """The docstring ``text`` rewritten for Markdown (see the module docstring)."""
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        # A ``::`` literal block: the indented lines after the blank line that follows.
        if stripped.endswith("::") and not stripped.startswith(">>>"):
            base = _indent(line)
            j = i + 1
            while j < len(lines) and not lines[j].strip():
                j += 1
            if j < len(lines) and _indent(lines[j]) > base:
                head = line.rstrip()[:-2].rstrip()
                if head.strip():
                    out.append(_ROLE.sub(_role, head) + ":")
                out.append("")
                block: list[str] = []
                k = j
                while k < len(lines) and (not lines[k].strip() or _indent(lines[k]) > base):
                    block.append(lines[k])
                    k += 1
                while block and not block[-1].strip():
                    block.pop()
                cut = min(_indent(b) for b in block if b.strip())
                out.extend(_fence([b[cut:] for b in block], " " * base))
                out.append("")
                i = k
                continue
        # A reST simple table (``=== ===`` rules): kept as preformatted text.
        if _TABLE_RULE.match(line):
            base = _indent(line)
            rules = 0
            k = i
            block = []
            while k < len(lines) and rules < 3:
                if _TABLE_RULE.match(lines[k]):
                    rules += 1
                block.append(lines[k][base:])
                k += 1
            if out and out[-1].strip():
                out.append("")
            out.extend(_fence(block, " " * base))
            out.append("")
            i = k
            continue
        # A hanging paragraph: a line with the rest of its block indented under it. The
        # block is dedented (Markdown would take it for code); a term line (short, or
        # heading a list) becomes a bold term of its own.
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if (
            stripped
            and not _BULLET.match(line)
            and not stripped.startswith(">>>")
            and nxt.strip()
            and _indent(nxt) > _indent(line)
            and (not out or not out[-1].strip())
        ):
            base = _indent(line)
            term = (len(stripped) <= 60 or _BULLET.match(nxt)) and not stripped.endswith((",", ";", "."))
            if term:
                out.append(" " * base + "**" + _ROLE.sub(_role, stripped) + "**")
                out.append("")
            else:
                out.append(_ROLE.sub(_role, line))
            k = i + 1
            body = []
            while k < len(lines) and (not lines[k].strip() or _indent(lines[k]) > base):
                body.append(lines[k])
                k += 1
            while body and not body[-1].strip():
                body.pop()
            cut = _indent(body[0]) - base
            lines[i + 1 : k] = [b[min(cut, _indent(b)) :] if b.strip() else "" for b in body] + [""]
            i += 1
            continue
        # A doctest: ``>>>`` lines and their output, up to a blank line.
        if stripped.startswith(">>>"):
            base = _indent(line)
            block = []
            k = i
            while k < len(lines) and lines[k].strip():
                text = lines[k][base:] if _indent(lines[k]) >= base else lines[k].strip()
                block.append(_DOCTEST_FLAG.sub("", text))
                k += 1
            if out and out[-1].strip():
                out.append("")
            out.extend(_fence(block, " " * base))
            out.append("")
            i = k
            continue
        # A list straight after a paragraph line needs a blank line in Markdown.
        if _BULLET.match(line) and out and out[-1].strip() and not _BULLET.match(out[-1]):
            prev = out[-1]
            if _indent(prev) >= _indent(line) and not prev.startswith(" " * (_indent(line) + 2)):
                out.append("")
        out.append(_ROLE.sub(_role, line))
        i += 1
    return "\n".join(out)


class RestToMarkdown(griffe.Extension):
    """Rewrites every docstring griffe loads with :func:`to_markdown`."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = to_markdown(obj.docstring.value)
