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


def load_yaml_strict(text: str) -> Any:
    """``yaml.safe_load(text)``, but a mapping key given twice raises ``yaml.YAMLError``."""
    import yaml

    return yaml.load(text, Loader=_strict_yaml_loader())  # a SafeLoader: no Python objects


def yaml_problem(err: Exception) -> str:
    """A YAML error in one line: what is wrong and where (PyYAML's own text spans lines)."""
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None)
    if mark is None or problem is None:
        return " ".join(str(err).split())
    context = getattr(err, "context", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}"
    return f"{context + ': ' if context else ''}{problem} at {where}"
