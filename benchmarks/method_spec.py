"""Method specs of the benchmarks' command lines: a registry name with ``key=value`` overrides."""

from __future__ import annotations

import yaml

__all__ = ["parse_spec"]


def parse_spec(text: str) -> tuple[str, dict]:
    """``"hybrid:lk_levels=3,engine=onnx"`` → ``("hybrid", {"lk_levels": 3, "engine": "onnx"})`` (values read as YAML)."""
    name, _, rest = text.partition(":")
    options = {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        options[key] = yaml.safe_load(value)
    return name, options
