"""Reading a scene: YAML file -> raw dict -> --set overrides -> typed, validated Scene.

Every problem becomes one line "FILE: dotted.key: message (got VALUE)"; the CLI prints them
and exits with code 2.
"""
from __future__ import annotations

import difflib
import re
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from .schema import SOLID_TYPES, Scene


class _Loader(yaml.SafeLoader):
    """YAML 1.1 reads 1e-5 (no dot) as a string; scenes mean the number, as YAML 1.2 does. A key given twice in
    one mapping is an error (PyYAML would keep the last silently)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                twice = key in seen
            except TypeError:  # an unhashable key: the base class says so
                break
            if twice:
                raise yaml.constructor.ConstructorError(None, None, f"the key {key!r} is given twice",
                                                        key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |\.[0-9_]+(?:[eE][-+][0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def yaml_load(text: str):
    return yaml.load(text, Loader=_Loader)


class ConfigError(Exception):
    """Invalid scene or arguments; ``problems`` holds one line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def read_yaml(path: str | Path) -> dict:
    path = Path(path)
    if path.is_dir():
        raise ConfigError([f"{path}: is a folder, not a YAML scene file"])
    if not path.is_file():
        raise ConfigError([f"{path}: no such file"])
    try:
        data = yaml_load(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        line = path.read_bytes()[:exc.start].count(b"\n") + 1
        raise ConfigError([f"{path}: line {line}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x}); save the "
                           f"scene as UTF-8"]) from None
    except OSError as exc:
        raise ConfigError([f"{path}: cannot be read ({exc.strerror})"]) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError([f"{path}:{where}: not valid YAML: {problem}"]) from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError([f"{path}: the top level must be a mapping of keys, got {type(data).__name__}"])
    return data


def parse_override(text: str) -> tuple[list[str], Any]:
    """``a.b.0.c=VALUE`` -> (["a", "b", "0", "c"], yaml-typed VALUE)."""
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError([f"--set {text!r}: expected dotted.key=value"])
    parts = key.split(".")
    if any(not p for p in parts):
        raise ConfigError([f"--set {text!r}: empty part in key {key!r}"])
    try:
        parsed = yaml_load(value) if value.strip() else None
    except yaml.YAMLError:
        raise ConfigError([f"--set {key}: value {value!r} is not valid YAML"]) from None
    return parts, parsed


def apply_override(data: dict, parts: list[str], value: Any) -> None:
    """Set ``data[parts]`` in place; list items by index, mappings created on the way."""
    node: Any = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            if not part.isdigit():
                raise ConfigError([f"--set {'.'.join(parts)}: {where}: a list index is needed, got {part!r}"])
            index = int(part)
            if index > len(node):
                raise ConfigError([f"--set {'.'.join(parts)}: {where}: index {index} is out of range "
                                   f"(the list has {len(node)} items)"])
            if index == len(node):
                node.append({} if not last else None)
            if last:
                node[index] = value
            else:
                if node[index] is None:
                    node[index] = {}
                node = node[index]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                if node.get(part) is None:
                    node[part] = {} if not parts[depth + 1].isdigit() else []
                node = node[part]
        else:
            parent = ".".join(parts[:depth])
            raise ConfigError([f"--set {'.'.join(parts)}: {parent} holds a value ({_short(node)}), "
                               f"not a mapping or list"])


def _dotted(loc: tuple) -> str:
    """Pydantic's error location -> the dotted key a user types (tags of unions dropped)."""
    out: list[str] = []
    for i, item in enumerate(loc):
        if isinstance(item, str) and item in SOLID_TYPES and i > 0 and isinstance(loc[i - 1], int):
            continue
        if isinstance(item, str) and item.startswith("function-"):
            continue
        out.append(str(item))
    return ".".join(out) if out else "(top level)"


def _models(annotation) -> list[type[BaseModel]]:
    """The models a field's annotation may hold: through Optional, unions (a solid's types), Annotated and lists."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models(arg)]


def _close_key(loc: tuple) -> str | None:
    """The key of the model at ``loc`` (an unknown key's location) that the unknown one is most likely a typo of."""
    here: list[type[BaseModel]] = [Scene]
    for item in loc[:-1]:
        if isinstance(item, int):
            continue  # a list's entry: its element's models are already in ``here``
        tagged = [m for m in here if item not in m.model_fields and "type" in m.model_fields
                  and item in typing.get_args(m.model_fields["type"].annotation)]
        here = tagged or [m for model in here if item in model.model_fields
                          for m in _models(model.model_fields[item].annotation)]
    names = sorted({name for model in here for name in model.model_fields})
    close = difflib.get_close_matches(str(loc[-1]), names, n=1, cutoff=0.75)
    return close[0] if close else None


def format_validation_error(source: str, exc: ValidationError) -> list[str]:
    lines = []
    for err in exc.errors():
        key = _dotted(err["loc"])
        msg = err["msg"]
        if err["type"] == "missing":
            lines.append(f"{source}: {key}: required key is missing")
        elif err["type"] == "extra_forbidden":
            near = _close_key(err["loc"])
            hint = f"; did you mean {near}?" if near else ""
            lines.append(f"{source}: {key}: unknown key (got {_short(err['input'])}){hint}")
        else:
            lines.append(f"{source}: {key}: {msg} (got {_short(err['input'])})")
    return lines


def load_scene(path: str | Path, overrides: list[str] | None = None, *, check_geometry: bool = True) -> Scene:
    """Read, override and validate a scene; raise ConfigError listing every problem."""
    source = str(path)
    data = read_yaml(path)
    for text in overrides or []:
        parts, value = parse_override(text)
        apply_override(data, parts, value)
    return scene_from_dict(data, source, check_geometry=check_geometry)


def scene_from_dict(data: dict, source: str = "<scene>", *, check_geometry: bool = True) -> Scene:
    from .validate import validate_scene

    try:
        scene = Scene.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(source, exc)) from None
    problems = validate_scene(scene, check_geometry=check_geometry)
    if problems:
        raise ConfigError([f"{source}: {p}" for p in problems])
    return scene


def scene_to_dict(scene: Scene) -> dict:
    """The fully resolved scene (defaults filled in), as plain data for config.yaml."""
    return scene.model_dump(mode="json")
