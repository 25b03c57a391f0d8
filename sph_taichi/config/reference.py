"""The scene key reference, generated from the schema so that it cannot drift from it.

``python -m sph_taichi.config.reference`` prints it as Markdown; scripts/gen_config_reference.py
writes it into README.md between markers, and a test checks that the README is current.
"""
from __future__ import annotations

import types
import typing

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from .schema import Scene

BEGIN = "<!-- config-reference:begin -->"
END = "<!-- config-reference:end -->"


def _type_name(annotation) -> str:
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Literal:
        return " \\| ".join(repr(a).replace("'", "") for a in args)
    if origin is typing.Union or origin is types.UnionType:
        names = [_type_name(a) for a in args if a is not type(None)]
        return " or ".join(names) + (" or null" if type(None) in args else "")
    if origin is list:
        return f"list of {_type_name(args[0])}" if args else "list"
    if origin is typing.Annotated:
        return _type_name(args[0])
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "mapping"
    return getattr(annotation, "__name__", str(annotation))


def _models_in(annotation) -> list[type[BaseModel]]:
    """Pydantic models inside an annotation (list items, union variants)."""
    origin = typing.get_origin(annotation)
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    out = []
    for a in typing.get_args(annotation):
        if not isinstance(a, (str, int, float)) and a is not type(None):
            out.extend(_models_in(a))
    return out if origin is not typing.Literal else []


def _default(field) -> str:
    if field.is_required():
        return "required"
    if field.default_factory is not None:
        value = field.default_factory()
        if isinstance(value, BaseModel):
            return ""
        return repr(value) if value != [] else "[]"
    if field.default is PydanticUndefined:
        return ""
    return "null" if field.default is None else repr(field.default)


def rows(model: type[BaseModel] = Scene, prefix: str = "") -> list[tuple[str, str, str, str]]:
    out = []
    for name, field in model.model_fields.items():
        key = f"{prefix}{name}"
        annotation = field.annotation
        is_list = typing.get_origin(annotation) is list
        sub = _models_in(annotation)
        if sub and name == "type":
            continue
        desc = (field.description or "").replace("|", "\\|")
        if sub:
            if is_list:
                out.append((key, "list", _default(field), desc))
                for m in sub:
                    tag = m.model_fields.get("type")
                    label = ""
                    if tag is not None:
                        label = f" (type: {typing.get_args(tag.annotation)[0]})"
                        out.append((f"{key}.N.type", _type_name(tag.annotation), "required",
                                    f"Kind of item{label}."))
                    for r in rows(m, f"{key}.N."):
                        if r[0].endswith(".type"):
                            continue
                        out.append((r[0], r[1], r[2], (r[3] + label) if label else r[3]))
            else:
                out.extend(rows(sub[0], f"{key}."))
        else:
            out.append((key, _type_name(annotation), _default(field), desc))
    return out


def markdown() -> str:
    lines = [
        "Every key below can be set in the YAML file or with `--set KEY=VALUE` (list items by index,",
        "e.g. `--set fluids.0.size=[0.146,0.146]` or `--set fluids.0.size.1=0.2`). Units are SI. Every",
        "number must be finite: `.inf` and `.nan` are refused (exit 2), so an open bound takes a large number.",
        "",
        "| key | type | default | meaning |",
        "|---|---|---|---|",
    ]
    seen = set()
    for key, typ, default, desc in rows():
        if (key, desc) in seen:
            continue
        seen.add((key, desc))
        lines.append(f"| `{key}` | {typ} | {default.replace('|', '/')} | {desc} |")
    return "\n".join(lines) + "\n"


def update_readme(text: str) -> str:
    """README text with the block between the markers replaced by the current reference."""
    if BEGIN not in text or END not in text:
        raise ValueError("README.md has no config-reference markers")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{markdown()}{END}{tail}"


if __name__ == "__main__":
    print(markdown(), end="")
