"""YAML read strictly: PyYAML's safe loader, but a mapping key given twice is refused (PyYAML
keeps the last one silently), and its errors in one line. Experiment files and rl-zoo-style
hyperparameter files are both read this way."""

from __future__ import annotations

from typing import Any


def _strict_yaml_loader() -> type:
    """PyYAML's SafeLoader, refusing a mapping key given twice (PyYAML keeps the last)."""
    import yaml

    class StrictLoader(yaml.SafeLoader):
        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":  # "<<" keys may be overridden
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: the constructor refuses it below
                    continue
                line = key_node.start_mark.line + 1
                if first is not None:
                    raise yaml.constructor.ConstructorError(
                        None,
                        None,
                        f"the key {key!r} is set twice (lines {first} and {line}); set it once",
                    )
                seen[key] = line
            return super().construct_mapping(node, deep=deep)

    return StrictLoader


# Bounds on what a config or hyperparameter file may be: far beyond any real one, small
# enough that a hostile file (a "billion laughs" of nested aliases, a huge document) is
# refused at once rather than growing to gigabytes when the config is stored as JSON.
MAX_YAML_CHARS = 1_000_000
MAX_YAML_VALUES = 100_000  # values once every alias is expanded


def read_bounded(path: Any) -> bytes:
    """A config or hyperparameter file's bytes, refused (``OSError`` with the reason) if it
    is longer than any such file may be: it is not read into memory first."""
    import os

    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size > 4 * MAX_YAML_CHARS:  # UTF-8: at most 4 bytes a character
            raise OSError(
                f"it is {size:,} bytes long; a config or hyperparameter file may be at most "
                f"{MAX_YAML_CHARS:,} characters"
            )
        return f.read(4 * MAX_YAML_CHARS + 1)


def _refused(message: str) -> Exception:
    import yaml

    class YAMLRefused(yaml.YAMLError):
        pass

    err = YAMLRefused(message)
    err.refused = True
    return err


def _expanded_size(node: Any) -> int:
    """How many values ``node`` holds with every alias expanded (aliases share their node:
    each node's size is counted once and reused, so this is linear in the document)."""
    import yaml

    sizes: dict[int, int] = {}
    active: set[int] = set()

    def size(n: Any) -> int:
        key = id(n)
        if key in sizes:
            return sizes[key]
        if key in active:
            raise _refused("an alias refers to a value that contains it (a recursive alias)")
        active.add(key)
        if isinstance(n, yaml.SequenceNode):
            total = 1 + sum(size(c) for c in n.value)
        elif isinstance(n, yaml.MappingNode):
            total = 1 + sum(size(k) + size(v) for k, v in n.value)
        else:
            total = 1
        active.discard(key)
        sizes[key] = total
        if total > MAX_YAML_VALUES:
            raise _refused(
                f"it holds more than {MAX_YAML_VALUES:,} values once its aliases (*name) are "
                "expanded; write the values out, or use fewer aliases"
            )
        return total

    return size(node)


def load_yaml_strict(text: str) -> Any:
    """``yaml.safe_load(text)``, but a mapping key given twice raises ``yaml.YAMLError``, and
    so do a text longer than ``MAX_YAML_CHARS`` and one whose aliases expand to more than
    ``MAX_YAML_VALUES`` values (checked on the composed document, before anything is built).
    A refusal has the attribute ``refused`` (see :func:`yaml_error`)."""
    if len(text) > MAX_YAML_CHARS:
        raise _refused(
            f"it is {len(text):,} characters long; a config or hyperparameter file may be at "
            f"most {MAX_YAML_CHARS:,}"
        )
    loader = _strict_yaml_loader()(text)  # a SafeLoader: no Python objects
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _expanded_size(node)
        return loader.construct_document(node)
    finally:
        loader.dispose()


def yaml_error(path: Any, err: Exception) -> str:
    """The one-line message for a YAML file that could not be read: "not valid YAML (what,
    where)", or "refused (why)" for what :func:`load_yaml_strict` bounds."""
    if getattr(err, "refused", False):
        return f"{path}: refused ({err})"
    return f"{path}: not valid YAML ({yaml_problem(err)})"


def yaml_problem(err: Exception) -> str:
    """A YAML error in one line: what is wrong and where (PyYAML's own text spans lines)."""
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None)
    if mark is None or problem is None:
        return " ".join(str(err).split())
    context = getattr(err, "context", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}"
    return f"{context + ': ' if context else ''}{problem} at {where}"
