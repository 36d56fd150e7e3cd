"""IDF text: read it into objects, write objects back, and compare two models field by field.

An IDF object is its class name and its field values in order (:class:`IdfObject`); the
reader drops comments (``!`` to the end of a line) and keeps empty fields, so a field's
position is its meaning. Comparison (:func:`compare`) pairs objects by class and name
(the first field) and reports every difference as a :class:`FieldDifference`; values are
compared case-insensitively, numbers numerically, and trailing empty fields are ignored
(EnergyPlus reads an absent trailing field as an empty one).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Iterable


@dataclass(frozen=True)
class IdfObject:
    """One IDF object: its class (e.g. ``"Schedule:Compact"``) and field values in order."""

    kind: str
    fields: tuple[str, ...]

    @property
    def name(self) -> str:
        """The first field (the name of most objects; the only value of e.g. ``Version``)."""
        return self.fields[0] if self.fields else ""

    def key(self) -> tuple[str, str]:
        """(class, name), upper-cased: what pairs objects of two models."""
        return self.kind.upper(), self.name.upper()


def _strip_comments(text: str) -> str:
    return "\n".join(line.split("!", 1)[0] for line in text.splitlines())


def read_idf(text: str) -> list[IdfObject]:
    """The objects of an IDF text, in file order.

    Raises
    ------
    ValueError
        The text ends inside an object (no closing ``;``).
    """
    body = _strip_comments(text)
    objects = []
    chunks = body.split(";")
    if chunks[-1].strip():
        raise ValueError(f"IDF text ends inside an object: {chunks[-1].strip()[:60]!r}")
    for chunk in chunks[:-1]:
        parts = [p.strip() for p in chunk.split(",")]
        if not parts[0]:
            if any(parts):
                raise ValueError(f"IDF object without a class name: {chunk.strip()[:60]!r}")
            continue
        objects.append(IdfObject(parts[0], tuple(parts[1:])))
    return objects


def write_idf(objects: Iterable[IdfObject]) -> str:
    """IDF text of ``objects`` (one field per line, no comments)."""
    out = []
    for obj in objects:
        if obj.fields:
            lines = [f"{obj.kind},"] + [f"  {v}," for v in obj.fields[:-1]] + [f"  {obj.fields[-1]};"]
        else:
            lines = [f"{obj.kind};"]
        out.append("\n".join(lines))
    return "\n\n".join(out) + "\n"


def _number(text: str) -> float | None:
    try:
        x = float(text)
    except ValueError:
        return None
    return x if math.isfinite(x) else None


def same_value(a: str, b: str, rel: float = 1e-9) -> bool:
    """Whether two field values mean the same: equal ignoring case, or equal numbers."""
    if a.strip().lower() == b.strip().lower():
        return True
    x, y = _number(a), _number(b)
    return x is not None and y is not None and math.isclose(x, y, rel_tol=rel, abs_tol=1e-12)


@dataclass(frozen=True)
class FieldDifference:
    """One difference between two models.

    Attributes
    ----------
    kind, name : the object's class and name (upper case).
    field : 1-based field position (0: the whole object is in one model only).
    left, right : the values (None: the field or object is absent on that side).
    """

    kind: str
    name: str
    field: int
    left: str | None
    right: str | None


def _trimmed(fields: tuple[str, ...]) -> tuple[str, ...]:
    end = len(fields)
    while end and not fields[end - 1]:
        end -= 1
    return fields[:end]


def compare(left: Iterable[IdfObject], right: Iterable[IdfObject]) -> list[FieldDifference]:
    """Every difference between two models, objects paired by (class, name).

    An object in one model only is one difference with ``field=0``; objects in both are
    compared field by field (trailing empty fields ignored). Objects repeated under one
    key (e.g. two unnamed ``Output:Variable``) are paired in order.
    """
    def by_key(objs: Iterable[IdfObject]) -> dict[tuple[str, str], list[IdfObject]]:
        out: dict[tuple[str, str], list[IdfObject]] = {}
        for o in objs:
            out.setdefault(o.key(), []).append(o)
        return out

    a, b = by_key(left), by_key(right)
    diffs: list[FieldDifference] = []
    for key in list(a) + [k for k in b if k not in a]:
        la, lb = a.get(key, []), b.get(key, [])
        for i in range(max(len(la), len(lb))):
            if i >= len(lb):
                diffs.append(FieldDifference(*key, 0, ",".join(la[i].fields), None))
                continue
            if i >= len(la):
                diffs.append(FieldDifference(*key, 0, None, ",".join(lb[i].fields)))
                continue
            fa, fb = _trimmed(la[i].fields), _trimmed(lb[i].fields)
            for k in range(max(len(fa), len(fb))):
                va = fa[k] if k < len(fa) else None
                vb = fb[k] if k < len(fb) else None
                if va is None or vb is None or not same_value(va, vb):
                    if (va or "") == "" and (vb or "") == "":
                        continue
                    diffs.append(FieldDifference(*key, k + 1, va, vb))
    return diffs
