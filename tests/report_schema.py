"""The preflight report schema run over every report the tests write (conftest's autouse fixture)
and every report built in the test process (``build_report`` wrapped): a report that does not
validate fails the test that made it."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path


@lru_cache(maxsize=1)
def validator():
    import jsonschema

    from inkproof.preflight import schema_path

    schema = json.loads(schema_path().read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def is_report(doc) -> bool:
    """A preflight report (not the index preflight.json, not batch.json, not a settings record)."""
    return isinstance(doc, dict) and "schema_version" in doc and "findings" in doc and "job" in doc


def schema_errors(doc) -> list[str]:
    """Where ``doc`` breaks the schema: one line per error (path: message); [] when it validates."""
    return [f"{'/'.join(map(str, e.absolute_path)) or '(root)'}: {e.message}"
            for e in validator().iter_errors(doc)]


def invalid_reports(paths) -> dict[str, list[str]]:
    """Report files among ``paths`` (JSON files; others are skipped) → their schema errors, for those
    that break it."""
    bad = {}
    for path in paths:
        try:
            doc = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if is_report(doc):
            errors = schema_errors(doc)
            if errors:
                bad[str(path)] = errors
    return bad
