"""A griffe extension for the API reference: ``name : description`` fields read as descriptions.

Many of the project's numpy-style docstrings put a parameter's or attribute's description
after the colon (``seed : run seed (episode seeds derive from it).``), where numpy style puts
the type; the type is in the signature's annotation. Read as written, the reference would show
the sentence as the type. This extension rewrites such a field to ``name`` followed by the text
as the first line of its description, before the docstring is parsed, so the reference shows
the annotation as the type and the whole text as the description. Fields whose text looks like
a type (``str, optional``, ``sequence of int``) are left alone. Sphinx roles
(``:func:`train```), which Markdown does not know, become plain code spans.
"""
from __future__ import annotations

import re
from typing import Any

import griffe

#: Sections whose entries are ``name : type`` fields.
FIELD_SECTIONS: tuple[str, ...] = ("Parameters", "Other Parameters", "Attributes")
_FIELD = re.compile(r"(?P<names>\*{0,2}[A-Za-z_]\w*(?:\s*,\s*\*{0,2}[A-Za-z_]\w*)*)\s+:\s+(?P<text>\S.*)")
_TYPE = re.compile(r"[\w.\[\]|, *]+")
#: Words a type never starts with (a description often does).
_PROSE_START = ("the", "a", "an", "one", "whether", "how", "what", "where", "which")
_ROLE = re.compile(r":(?:py:)?(?:func|meth|class|attr|data|mod|obj|exc|const):`~?([^`]+)`")


def looks_like_type(text: str) -> bool:
    """True for a numpy field's type (``int``, ``str, optional``), False for prose."""
    words = text.replace(",", " ").split()
    return bool(_TYPE.fullmatch(text)) and len(words) <= 6 and words[0].lower() not in _PROSE_START


def rewrite_fields(docstring: str) -> str:
    """The docstring with every prose ``name : text`` field of :data:`FIELD_SECTIONS` split."""
    lines = docstring.splitlines()
    out: list[str] = []
    section = None
    for i, line in enumerate(lines):
        underline = i + 1 < len(lines) and re.fullmatch(r"-{3,}", lines[i + 1].strip() or "x")
        if underline and line.strip():
            section = line.strip()
        match = _FIELD.fullmatch(line) if section in FIELD_SECTIONS else None
        if match and not looks_like_type(match["text"]):
            out += [match["names"], f"    {match['text']}"]
        else:
            out.append(line)
    return "\n".join(out)


def strip_roles(docstring: str) -> str:
    """The docstring with Sphinx roles (``:class:`X```) as code spans (```X```)."""
    return _ROLE.sub(r"``\1``", docstring)


class NumpyProseFields(griffe.Extension):
    """Apply :func:`rewrite_fields` and :func:`strip_roles` to every docstring as griffe loads it."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        """Rewrite the object's docstring in place (before it is parsed)."""
        if obj.docstring is not None:
            obj.docstring.value = strip_roles(rewrite_fields(obj.docstring.value))
