"""Reading YAML safely: plain data only, bounded in size, duplicate keys refused.

``yaml.SafeLoader`` never executes tags, but it lets a small file describe a huge document
(nested aliases: 2 KB can stand for gigabytes once walked) and silently keeps the last of two
equal keys. This loader refuses both, accepts merge keys (``<<: *defaults``, plain data), reads YAML 1.2 floats such as ``2e0`` as numbers (YAML 1.1
resolvers read them as strings, so the same spelling would be a number in one field and text in
another), and bounds the text size.
"""

from __future__ import annotations

import re
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import yaml

from pipeline.spec.faults import InputError

MAX_BYTES = 1 << 20          # a problem file is a page of text; 1 MiB is generous
MAX_NODES = 200_000          # nodes of the document with every alias expanded
MERGE_TAG = "tag:yaml.org,2002:merge"

_FLOAT_12 = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)?
    |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X)


class _Loader(yaml.SafeLoader):
    """SafeLoader + alias-expansion bound + duplicate-key check + YAML 1.2 floats."""

    def compose_document(self):  # noqa: D102 - PyYAML hook
        node = super().compose_document()
        _expanded_size(node)
        return node

    def construct_mapping(self, node, deep=False):  # noqa: D102 - PyYAML hook
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == MERGE_TAG:  # ``<<: *defaults``: SafeConstructor merges it below
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                hash(key)
            except TypeError:
                raise yaml.constructor.ConstructorError(None, None, "a mapping key must be plain text or a "
                                                        "number", key_node.start_mark) from None
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {str(key)[:40]!r} (first at line {seen[key] + 1})",
                    key_node.start_mark)
            seen[key] = key_node.start_mark.line
        # flattens merge keys first: the mapping's own keys override the merged ones (YAML's merge
        # key type), which is why only the own keys are checked for duplicates above
        return super().construct_mapping(node, deep=deep)


# integers stay integers: the 1.2 float pattern only applies where the 1.1 int pattern does not
_Loader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
for _ch in list("-+0123456789."):
    _Loader.yaml_implicit_resolvers.setdefault(_ch, [])
    _Loader.yaml_implicit_resolvers[_ch] = [r for r in _Loader.yaml_implicit_resolvers[_ch]
                                           if r[0] != "tag:yaml.org,2002:float"]
    _Loader.yaml_implicit_resolvers[_ch].append(("tag:yaml.org,2002:float", _FLOAT_12))


class _TooBig(Exception):
    pass


def _expanded_size(root) -> int:
    """Nodes of the document as walked with aliases expanded, memoised per node; raises _TooBig."""
    memo: dict[int, int] = {}

    def size(node) -> int:
        k = id(node)
        if k in memo:
            return memo[k]
        memo[k] = 1  # a recursive alias counts once while it is being sized
        if isinstance(node, yaml.SequenceNode):
            total = 1 + sum(size(c) for c in node.value)
        elif isinstance(node, yaml.MappingNode):
            total = 1 + sum(size(a) + size(b) for a, b in node.value)
        else:
            total = 1 + len(node.value) // 64  # long scalars weigh their length
        if total > MAX_NODES:
            raise _TooBig
        memo[k] = total
        return total

    return size(root) if root is not None else 0


def parse_yaml(text: str, where: str) -> Any:
    """Plain data from YAML text; InputError naming ``where`` for anything else."""
    if len(text) > MAX_BYTES:
        raise InputError(where, [("", f"file too large ({len(text)} characters > {MAX_BYTES})")])
    try:
        loader = _Loader(text)  # a SafeLoader: plain data only, never yaml.load's full loader
        try:
            return loader.get_single_data()
        finally:
            loader.dispose()
    except _TooBig:
        raise InputError(where, [("", f"document too large once its aliases are expanded (> {MAX_NODES} "
                                      "nodes); write the values out")]) from None
    except RecursionError:
        raise InputError(where, [("", "document nested too deeply")]) from None
    except yaml.constructor.ConstructorError as exc:
        tag = getattr(exc, "problem", "") or ""
        mark = exc.problem_mark
        where_line = f" at line {mark.line + 1}" if mark else ""
        if "duplicate key" in tag or "mapping key" in tag or "merging" in tag:
            raise InputError(where, [("", f"{tag}{where_line}")]) from None
        raise InputError(where, [("", f"YAML tag refused{where_line}: {tag[:80]} (only plain data is accepted)")]) \
            from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        raise InputError(where, [("", f"not valid YAML: {at}{str(getattr(exc, 'problem', exc))[:120]}")]) from None


def read_yaml(path: Path | Traversable) -> tuple[Any, str]:
    """Safe-load a YAML file: (data, text); InputError with a one-line message otherwise."""
    where = str(path)
    if isinstance(path, Path) and path.exists() and not path.is_file():  # never read a pipe or a device
        what = "a folder" if path.is_dir() else "not a regular file (a device, a pipe or a socket)"
        raise InputError(where, [("", f"exists but is {what}, not a YAML file")])
    try:
        if isinstance(path, Path) and path.is_file() and path.stat().st_size > MAX_BYTES:
            raise InputError(where, [("", f"file too large ({path.stat().st_size} bytes > {MAX_BYTES})")])
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(where, [("", "file not found")]) from None
    except IsADirectoryError:
        raise InputError(where, [("", "is a folder, not a problem file")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(where, [("", f"cannot read file ({type(exc).__name__})")]) from None
    return parse_yaml(text, where), text
