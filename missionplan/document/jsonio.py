"""JSON as this project writes it: numpy values as plain numbers, NaN and infinity as null."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def json_safe(value: Any) -> Any:
    """The value with numpy arrays and scalars made plain, and non-finite floats as None."""
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def dumps(doc: Any, indent: int | None = 2) -> str:
    return json.dumps(json_safe(doc), indent=indent, allow_nan=False)


def document_dumps(doc: dict[str, Any], indent: int | None = 2) -> str:
    """The ``--json`` document (a plan, or an error) as text; its keys are described by
    ``missionplan/document/plan-document.schema.json``. Every writer of the document calls this, as
    ``jsonio.document_dumps`` (never imported by name): the CLI's ``--json``, ``missionplan batch``'s
    results.jsonl and the MAVProxy module's ``missionplan save FILE.json``; so the tests can check
    each document written against the schema in one place."""
    return dumps(doc, indent)


def document_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of the ``--json`` document: the file shipped with the package,
    with each planner's options added to ``params`` as the planner declares them (planners.OPTIONS),
    so that a new option is described where it is declared."""
    from importlib.resources import files

    from missionplan.planners import OPTIONS, title_of

    text = files("missionplan.document").joinpath("plan-document.schema.json").read_text()
    schema: dict[str, Any] = json.loads(text)
    params = schema["$defs"]["plan"]["properties"]["params"]
    for name, option in OPTIONS.items():
        json_type = JSON_TYPES[option.kind]
        kind: dict[str, Any]
        if option.spec.choices is not None:
            kind = {"enum": list(option.spec.choices)}
        else:
            kind = {"type": [json_type, "null"] if option.optional else json_type}
        params["properties"][name] = {**kind, "description": f"{title_of(option.planner)}: {option.spec.help}."}
        params["required"].append(name)
    return schema


JSON_TYPES = {"bool": "boolean", "int": "integer", "float": "number", "str": "string"}
