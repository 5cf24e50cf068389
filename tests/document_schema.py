"""The ``--json`` document against its schema (missionplan/document/plan-document.schema.json).

``check_document`` is what the suite runs on every document it makes: conftest's autouse fixture
wraps ``missionplan.document.jsonio.document_dumps`` (the one writer of the document, in this process) and
``tests.helpers.cli_process`` reads back what a fresh ``missionplan`` wrote.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from jsonschema import Draft202012Validator

from missionplan.document.jsonio import document_schema

SCHEMA = document_schema()
Draft202012Validator.check_schema(SCHEMA)
VALIDATOR = Draft202012Validator(SCHEMA)
# each branch of the root's oneOf on its own, for error messages that name the key (oneOf's say only "not valid")
_BRANCH = {
    kind: Draft202012Validator({"$defs": SCHEMA["$defs"], "$ref": f"#/$defs/{kind}"}) for kind in ("plan", "error")
}


def problems(doc: Any) -> list[str]:
    """Every way ``doc`` breaks the schema, each as ``path: message``; [] when it is a valid document."""
    if not VALIDATOR.is_valid(doc):
        branch = _BRANCH["error" if isinstance(doc, dict) and "error" in doc else "plan"]
        errors = list(branch.iter_errors(doc)) or list(VALIDATOR.iter_errors(doc))
        return [f"{'/'.join(map(str, e.absolute_path)) or '(root)'}: {e.message[:300]}" for e in errors]
    return []


def check_document(doc: Any, where: str = "the --json document") -> None:
    found = problems(doc)
    assert not found, f"{where} does not match missionplan/document/plan-document.schema.json:\n  " + "\n  ".join(found)


def check_text(text: str, where: str = "the --json document") -> Any:
    doc = json.loads(text)
    check_document(doc, where)
    return doc


def check_written(path: Path, where: str | None = None) -> Any:
    """The document in ``path`` (one per line for a .jsonl), checked; returns it (a list for .jsonl)."""
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".jsonl":
        return [check_text(line, f"{path} line {i}") for i, line in enumerate(text.splitlines(), 1)]
    return check_text(text, where or str(path))


__all__ = ["SCHEMA", "check_document", "check_text", "check_written", "problems"]
