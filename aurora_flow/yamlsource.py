"""Safe YAML loading that remembers where every key and value came from.

PyYAML's composer gives each node a start mark; we build plain Python data from the node
tree (with ``SafeLoader`` scalar rules) and record, for every path of keys/indices, the
line and column of the value and of its key. Error messages can then say
``pipe.yaml:12:5: rom.params.order: must be ≥ 1``. Duplicate keys are errors (PyYAML would
silently keep the last one).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import yaml

Path = tuple[str | int, ...]


@dataclass
class SourceMap:
    """Positions (1-based line, column) of values and keys by path."""

    filename: str
    values: dict[Path, tuple[int, int]] = field(default_factory=dict)
    keys: dict[Path, tuple[int, int]] = field(default_factory=dict)

    def locate(self, path: Path, *, key: bool = False) -> tuple[int, int]:
        """Position of ``path`` (its key if ``key``), else of its longest recorded prefix."""
        table = self.keys if key else self.values
        if path in table:
            return table[path]
        for cut in range(len(path) - 1, -1, -1):
            prefix = path[:cut]
            if prefix in self.values:
                return self.values[prefix]
        return (1, 1)


class YAMLSyntaxError(ValueError):
    """Malformed YAML, with file, line and column."""

    def __init__(self, filename: str, line: int, column: int, message: str) -> None:
        self.filename, self.line, self.column = filename, line, column
        super().__init__(f"{filename}:{line}:{column}: YAML syntax error: {message}")


def load_yaml(text: str, filename: str = "<string>") -> tuple[Any, SourceMap]:
    """Parse ``text`` safely; return (data, source map). Raises :class:`YAMLSyntaxError`."""
    source = SourceMap(filename)
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return {}, source
        data = _build(node, (), loader, source)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark else (1, 1)
        raise YAMLSyntaxError(filename, line, col, exc.problem or str(exc)) from None
    except yaml.YAMLError as exc:
        raise YAMLSyntaxError(filename, 1, 1, str(exc)) from None
    finally:
        loader.dispose()
    return data, source


def _pos(node: yaml.Node) -> tuple[int, int]:
    return node.start_mark.line + 1, node.start_mark.column + 1


def _build(node: yaml.Node, path: Path, loader: yaml.SafeLoader, source: SourceMap) -> Any:
    source.values[path] = _pos(node)
    if isinstance(node, yaml.MappingNode):
        loader.flatten_mapping(node)
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = loader.construct_object(key_node, deep=True)
            if not isinstance(key, (str, int, float, bool)) or key is None:
                line, col = _pos(key_node)
                raise YAMLSyntaxError(source.filename, line, col, f"mapping key must be a scalar, got {key!r}")
            if key in out:
                line, col = _pos(key_node)
                raise YAMLSyntaxError(source.filename, line, col, f"duplicate key {key!r}")
            source.keys[path + (key,)] = _pos(key_node)
            out[key] = _build(value_node, path + (key,), loader, source)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_build(item, path + (i,), loader, source) for i, item in enumerate(node.value)]
    return loader.construct_object(node, deep=True)
