"""report.json's contract: the JSON Schema (draft 2020-12) shipped with the package.

``shearer report --schema`` prints it; CI validates a report against it with any JSON
Schema validator. Every field is described there and in docs/report.md.
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

__all__ = ["SCHEMA_FILE", "schema", "schema_text"]

SCHEMA_FILE = "report.schema.json"


def schema_text() -> str:
    """The schema as shipped (UTF-8 JSON text)."""
    return str(resources.files("report").joinpath(SCHEMA_FILE).read_text(encoding="utf-8"))


def schema() -> dict[str, Any]:
    """The schema as a dict."""
    out: dict[str, Any] = json.loads(schema_text())
    return out


def _type_of(node: dict[str, Any]) -> str:
    if "$ref" in node:
        return "see `" + str(node["$ref"]).rsplit("/", 1)[-1] + "`"
    if "const" in node:
        return json.dumps(node["const"])
    if "enum" in node:
        return " or ".join(json.dumps(v) for v in node["enum"])
    if "oneOf" in node:
        return " or ".join(_type_of(n) for n in node["oneOf"])
    t = node.get("type", "any")
    kind = " or ".join(t) if isinstance(t, list) else str(t)
    if node.get("format") == "date-time":
        kind += " (ISO 8601)"
    return kind


def field_rows() -> list[tuple[str, str, str]]:
    """Every field of report.json: (path, type, description), for docs/report.md.

    ``a.b`` is a member, ``a[]`` an array's items, ``a.*`` any key; shared parts (the
    schema's ``$defs``) are listed once under their own name.
    """
    s = schema()
    rows: list[tuple[str, str, str]] = []

    def walk(node: dict[str, Any], path: str) -> None:
        if path:
            rows.append((path, _type_of(node), str(node.get("description", ""))))
        if "$ref" in node:
            return
        for key, sub in node.get("properties", {}).items():
            walk(sub, f"{path}.{key}" if path else key)
        extra = node.get("additionalProperties")
        if isinstance(extra, dict) and ("properties" in extra or "description" in extra):
            walk(extra, f"{path}.*")
        items = node.get("items")
        if isinstance(items, dict) and ("$ref" in items or "properties" in items):
            walk(items, f"{path}[]")
        for branch in node.get("oneOf", []):
            if "properties" in branch:
                walk(branch, path)

    walk(s, "")
    for name, sub in s.get("$defs", {}).items():
        walk(sub, name)
    return rows


def field_table() -> str:
    """:func:`field_rows` as a Markdown table."""
    lines = ["| field | type | what |", "|---|---|---|"]
    for path, kind, text in field_rows():
        cells = (c.replace("|", "/").replace("*", "\\*") for c in (kind, text))
        lines.append(f"| `{path}` | {' | '.join(cells)} |")
    return "\n".join(lines)
