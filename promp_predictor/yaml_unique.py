"""YAML as the project's files are read: ``yaml.safe_load``, except that a mapping naming a key
twice is an error at that key's line, not silently its last value (a targets file with ``Box``
twice, a parameter file with two ``threshold`` lines)."""

from __future__ import annotations

import yaml


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader whose mappings refuse a repeated key."""


_MERGE = "tag:yaml.org,2002:merge"


def _mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode) -> dict:
    seen = set()
    for key_node, _ in node.value:
        if key_node.tag == _MERGE:  # ``<<: *anchor``: its keys may be given again
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            repeated = key in seen
        except TypeError:  # a list or a mapping as a key
            raise yaml.constructor.ConstructorError(
                None, None, f"unhashable key {key!r}", key_node.start_mark) from None
        if repeated:
            raise yaml.constructor.ConstructorError(
                None, None, f"key {key!r} given twice", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=True)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)


def safe_load_unique(text: str):
    """The YAML document of ``text``, safely constructed; yaml.YAMLError for a repeated key."""
    return yaml.load(text, Loader=_UniqueKeyLoader)
