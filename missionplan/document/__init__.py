"""The ``--json`` document: its one writer (``jsonio.document_dumps``) and its JSON Schema
(``plan-document.schema.json``, with the planners' options added from their registry by
``jsonio.document_schema``).

Imports only the planners' option registry; the document's content comes from the typed results
(``PlanResult.to_dict`` and the workflow's steps).
"""
