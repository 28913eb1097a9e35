"""Spec field paths as a sweep names them, set in a spec's YAML data.

A path is the spec's own keys: `payload.mass`, `controller.qp.safety_angle`,
`robots[1].cable.length` (one robot), `robots[*].cable.length` (every robot). The rest of a
path after `controller.firmware.` is one parameter name (`controller.firmware.ctrlAtt.maxTilt`).
Sections the base spec leaves out are created (`sensing.mocap.noise` without a `sensing`
section); whether a field exists at all is the spec's validation to say ("unknown field").
"""

from __future__ import annotations

import copy
import re
from typing import Any

from cabletrans_cli.errors import InputError

_TOKEN = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_-]*)|\[(\d+|\*)\]")
EVERY = "*"


class PathError(ValueError):
    """A path that cannot be set in this spec: the message names the path."""


def parse_path(path: str) -> tuple:
    """The path's parts: str keys, int indices and EVERY; InputError for a malformed path."""
    parts: list = []
    at = 0
    while at < len(path):
        if path.startswith("controller.firmware.", 0) and parts == ["controller", "firmware"]:
            break
        m = _TOKEN.match(path, at)
        if m is None or (at == 0 and m.group(0).startswith(".")):
            raise InputError(f"{path!r}: not a spec field path (e.g. payload.mass, robots[*].cable.length)")
        key, index = m.groups()
        parts.append(key if key is not None else (EVERY if index == EVERY else int(index)))
        at = m.end()
    if parts[:2] == ["controller", "firmware"] and at < len(path):
        parts.append(path[len("controller.firmware."):])  # one parameter name, dots and all
    if not parts or not isinstance(parts[0], str):
        raise InputError(f"{path!r}: not a spec field path (e.g. payload.mass, robots[*].cable.length)")
    return tuple(parts)


def set_path(data: dict, path: str, value: Any) -> None:
    """Set the field in the spec data (a dict from YAML), in place; PathError if it cannot."""
    _set(data, parse_path(path), copy.deepcopy(value), "")


def _show(done: str, part) -> str:
    if isinstance(part, int) or part == EVERY:
        return f"{done}[{part}]"
    return f"{done}.{part}" if done else part


def _set(node: Any, parts: tuple, value: Any, done: str) -> None:
    part, rest = parts[0], parts[1:]
    here = _show(done, part)
    if isinstance(part, str) and part != EVERY:
        if not isinstance(node, dict):
            raise PathError(f"{done} is a value, not a section with fields")
        if not rest:
            node[part] = value
            return
        if node.get(part) is None:  # a section the spec leaves out: its defaults, then this field
            node[part] = [] if isinstance(rest[0], int) or rest[0] == EVERY else {}
        _set(node[part], rest, value, here)
        return
    if not isinstance(node, list):
        raise PathError(f"{done} is not a list")
    if part == EVERY:
        if not node:
            raise PathError(f"{done} is empty")
        for k, item in enumerate(node):
            if rest:
                _set(item, rest, value, _show(done, k))
            else:
                node[k] = copy.deepcopy(value)
        return
    if part >= len(node):
        raise PathError(f"{here}: the spec has {len(node)} {done.rsplit('.', 1)[-1] or 'item'}")
    if rest:
        _set(node[part], rest, value, here)
    else:
        node[part] = value
