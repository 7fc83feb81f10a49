"""Typed manifests: a frozen dataclass to JSON and back, every field checked.

A folder kind's manifest is one dataclass (its body: ``kind`` and ``version``
are the folder's, see :func:`caustics.formats.read_manifest`).  Its fields are
JSON's types spelled in Python: ``bool``, ``int``, ``float`` (finite),
``str``, :data:`FileName`, ``X | None``, ``tuple[X, ...]``, ``tuple[X, Y]``,
``dict[str, X]``, ``Literal[...]``, another such dataclass, or :data:`Json`
(a value kept as JSON, e.g. a bake's parameters, which
:class:`caustics.model.params.BakeParams` reads).  :func:`encode` writes the
fields in their declared order, every one (None as null); :func:`decode`
refuses a missing (unless its default is None), extra or mistyped field with a
ValueError naming its path (``files[3].floor_exr``), then runs the class's
``check()`` if it has one.  A reader turns that ValueError into
its one-line CausticsError.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import types
import typing
from pathlib import PurePosixPath
from typing import Any, Literal, NewType, TypeVar

import numpy as np

FileName = NewType("FileName", str)
"""A file of the folder, relative to it: no absolute path, no ``..``, no
backslash, no empty part (:func:`file_name`)."""

Json = NewType("Json", object)
"""A JSON value kept as it is (checked by whoever interprets it)."""

T = TypeVar("T")

# Deeper than any manifest caustics writes (they nest 5 levels); far below the
# recursion limit that a hostile file nesting 100,000 lists would hit in json.loads.
MAX_JSON_DEPTH = 32
_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')


def loads(text: str) -> object:
    """The JSON value of ``text``; ValueError if it is not JSON or nests deeper than
    :data:`MAX_JSON_DEPTH` (measured before parsing, so no recursion limit is met)."""
    brackets = np.frombuffer(_STRING.sub("", text).encode("utf-8", "surrogatepass"),
                             dtype=np.uint8)
    step = (np.isin(brackets, (ord("["), ord("{"))).astype(np.int32)
            - np.isin(brackets, (ord("]"), ord("}"))))
    if step.size and int(np.cumsum(step).max()) > MAX_JSON_DEPTH:
        raise ValueError(f"nested deeper than {MAX_JSON_DEPTH} levels")
    return json.loads(text)


def file_name(text: str) -> FileName:
    """``text`` as a :data:`FileName`; ValueError if it could leave its folder."""
    parts = PurePosixPath(text).parts
    if (not text or "\\" in text or text.startswith("/") or "\x00" in text
            or any(p in ("..", ".") for p in parts) or text.endswith("/")):
        raise ValueError(f"{text!r} is not a file name inside the folder")
    # Linux's NAME_MAX and PATH_MAX: a longer name fails in every call that looks it up.
    if max(len(p.encode("utf-8", "surrogatepass")) for p in parts) > 255 or len(text) > 4095:
        raise ValueError(f"{text[:40]!r}... is longer than a file name can be")
    return FileName(text)


def encode(value: object) -> object:
    """``value`` (a manifest dataclass, or any field of one) JSON-ready."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: encode(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (tuple, list)):
        return [encode(v) for v in value]
    if isinstance(value, dict):
        return {str(k): encode(v) for k, v in value.items()}
    return value


def decode(cls: type[T], doc: object, where: str = "manifest") -> T:
    """The ``cls`` dataclass of the JSON value ``doc``; ValueError naming the first bad
    field (``where`` is the path printed before it)."""
    return _value(cls, doc, where)


def _fields(cls: type, doc: object, where: str) -> Any:
    if not isinstance(doc, dict):
        raise ValueError(f"{where} is {_what(doc)}, not an object")
    hints = typing.get_type_hints(cls)
    fields = dataclasses.fields(cls)
    names = [f.name for f in fields]
    # An optional field (default None) may be left out: older writers omitted it.
    missing = [f.name for f in fields if f.name not in doc and f.default is not None]
    if missing:
        raise ValueError(f"{where} has no field {missing[0]!r}")
    extra = sorted(set(doc) - set(names))
    if extra:
        raise ValueError(f"{where} has an unknown field {extra[0]!r}")
    made = cls(**{n: _value(hints[n], doc[n], f"{where}.{n}") for n in names if n in doc})
    check = getattr(made, "check", None)
    if check is not None:
        try:
            check()
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
    return made


def _value(tp: Any, doc: object, where: str) -> Any:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return _fields(tp, doc, where)
    if origin in (typing.Union, types.UnionType):
        if doc is None and type(None) in args:
            return None
        rest = [a for a in args if a is not type(None)]
        if len(rest) != 1:
            raise TypeError(f"unsupported manifest type {tp!r}")
        return _value(rest[0], doc, where)
    if origin is tuple:
        return _tuple(args, doc, where)
    if origin is dict:
        if not isinstance(doc, dict):
            raise ValueError(f"{where} is {_what(doc)}, not an object")
        return {k: _value(args[1], v, f"{where}.{k}") for k, v in doc.items()}
    if origin is Literal:
        if doc not in args or isinstance(doc, bool) != isinstance(args[0], bool):
            raise ValueError(f"{where} is {doc!r}, not one of {', '.join(map(repr, args))}")
        return doc
    return _scalar(tp, doc, where)


def _tuple(args: tuple, doc: object, where: str) -> tuple:
    if not isinstance(doc, list):
        raise ValueError(f"{where} is {_what(doc)}, not a list")
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_value(args[0], v, f"{where}[{i}]") for i, v in enumerate(doc))
    if len(doc) != len(args):
        raise ValueError(f"{where} has {len(doc)} values, not {len(args)}")
    return tuple(_value(a, v, f"{where}[{i}]")
                 for i, (a, v) in enumerate(zip(args, doc, strict=True)))


def _scalar(tp: Any, doc: object, where: str) -> Any:
    if tp is Json:
        return doc
    if tp is FileName:
        if not isinstance(doc, str):
            raise ValueError(f"{where} is {_what(doc)}, not a file name")
        try:
            return file_name(doc)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
    if tp is bool:
        ok = isinstance(doc, bool)
    elif tp is int:
        ok = isinstance(doc, int) and not isinstance(doc, bool)
    elif tp is float:
        ok = isinstance(doc, (int, float)) and not isinstance(doc, bool) and math.isfinite(doc)
        doc = float(doc) if ok else doc
    elif tp is str:
        ok = isinstance(doc, str)
    else:
        raise TypeError(f"unsupported manifest type {tp!r}")
    if not ok:
        wanted = {float: "a finite number", int: "an integer", bool: "true or false",
                  str: "a string"}[tp]
        raise ValueError(f"{where} is {_what(doc)}, not {wanted}")
    return doc


def _what(doc: object) -> str:
    """A short description of a JSON value for messages."""
    text = repr(doc)
    return text if len(text) <= 40 else f"{type(doc).__name__} {text[:37]}..."
