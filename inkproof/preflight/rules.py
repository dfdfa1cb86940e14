"""Preflight rule sets: thresholds in TOML, each with its source (``profiles/rules/*.toml``).

A rule file::

    name = "my-shop"
    extends = "sheetfed-coated"        # a built-in name or a path (relative to this file)
    press = "FOGRA39"                  # the press profile the job is checked against

    [thresholds]
    tac-limit-percent = 300            # overrides the one key, keeps the rest

    [sources]
    tac-limit-percent = "our press, 2024 fingerprint"

    [severity]                         # optional: change the severity a check reports
    metallic-speck = "info"

``load_rules(spec)``: ``spec`` is a built-in name (``sheetfed-coated``, ``sheetfed-uncoated``,
``web-coated``, ``digital``) or a TOML path; ``None`` is ``sheetfed-coated``. Unknown keys, wrong
types and loops in ``extends`` are ``InputError``s naming the file.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from inkproof.errors import InputError
from inkproof.resources import profiles_dir

DEFAULT_RULES = "sheetfed-coated"
OVERPRINT_POLICIES = ("forbid", "allow", "require-knockout")
SEVERITIES = ("error", "warning", "info")

#: Every threshold key and its type; a rule set must give all of them (the built-ins do).
THRESHOLD_TYPES: dict[str, type] = {
    "check-dpi": float,
    "ink-threshold-percent": float,
    "tac-limit-percent": float,
    "tac-min-area-mm2": float,
    "metallic-min-line-mm": float,
    "metallic-min-area-mm2": float,
    "metallic-fraction-max-percent": float,
    "overprint-policy": str,
    "metallic-overprint-max-percent": float,
    "overlap-threshold-percent": float,
    "min-dpi": float,
    "gamut-delta-e-max": float,
}

#: The severity each check reports when it finds a problem (``[severity]`` overrides).
DEFAULT_SEVERITY = {
    "unknown-spot": "error",
    "duplicate-spot": "error",
    "tac": "error",
    "metallic-thin": "error",
    "metallic-speck": "warning",
    "metallic-fraction": "warning",
    "metallic-overprint": "error",
    "metallic-tint": "warning",
    "resolution": "warning",
    "output-intent": "warning",
    "profile-mismatch": "warning",
    "display-gamut": "warning",
    "rgb-content": "warning",
}


@dataclass(frozen=True)
class RuleSet:
    """Resolved thresholds with their sources, the press profile, severities, and the files read."""

    name: str
    description: str
    press: str
    thresholds: dict
    sources: dict
    severity: dict
    files: tuple[str, ...] = field(default=())

    def __getitem__(self, key: str):
        return self.thresholds[key]

    def to_json(self) -> dict:
        return {"name": self.name, "description": self.description, "press": self.press,
                "files": list(self.files),
                "thresholds": {k: {"value": v, "source": self.sources.get(k, "")}
                               for k, v in self.thresholds.items()},
                "severity": dict(self.severity)}


def builtin_rules() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in (profiles_dir() / "rules").glob("*.toml")))


def _locate(spec: str, relative_to: Path | None) -> Path:
    if spec in builtin_rules():
        return profiles_dir() / "rules" / f"{spec}.toml"
    path = Path(spec)
    if relative_to is not None and not path.is_absolute():
        path = relative_to / path
    if not path.is_file():
        raise InputError(f"unknown rule set {spec!r} (built-in: {', '.join(builtin_rules())}; "
                         "or give a .toml file)")
    return path


def _read(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read rule file ({e.__class__.__name__})", path) from None
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"rule file is not valid TOML: {e}", path) from None


def _layers(spec: str, relative_to: Path | None, seen: tuple[Path, ...]) -> list[tuple[Path, dict]]:
    path = _locate(spec, relative_to).resolve()
    if path in seen:
        raise InputError(f"rule files extend each other in a loop ({' → '.join(p.name for p in seen)})", path)
    data = _read(path)
    unknown = set(data) - {"name", "description", "extends", "press", "thresholds", "sources", "severity"}
    if unknown:
        raise InputError(f"unknown rule file key(s): {', '.join(sorted(unknown))}", path)
    parent = data.get("extends")
    if parent is None:
        return [(path, data)]
    if not isinstance(parent, str):
        raise InputError("'extends' must be a rule set name or a file name", path)
    return _layers(parent, path.parent, seen + (path,)) + [(path, data)]


def _check_value(key: str, value, path: Path):
    want = THRESHOLD_TYPES.get(key)
    if want is None:
        raise InputError(f"unknown threshold {key!r} (known: {', '.join(THRESHOLD_TYPES)})", path)
    if want is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
            raise InputError(f"threshold {key!r} must be a number ≥ 0, got {value!r}", path)
        return float(value)
    if key == "overprint-policy" and value not in OVERPRINT_POLICIES:
        raise InputError(f"overprint-policy must be one of {', '.join(OVERPRINT_POLICIES)}, got {value!r}", path)
    return value


def load_rules(spec: str | Path | None = None) -> RuleSet:
    """The rule set ``spec`` (built-in name or TOML path; None → ``sheetfed-coated``), with every
    ``extends`` parent applied first and each later file overriding key by key."""
    layers = _layers(str(spec or DEFAULT_RULES), None, ())
    name = description = press = ""
    thresholds: dict = {}
    sources: dict = {}
    severity = dict(DEFAULT_SEVERITY)
    for path, data in layers:
        name = str(data.get("name", path.stem))
        description = str(data.get("description", description))
        press = str(data.get("press", press))
        for table in ("thresholds", "sources", "severity"):
            if not isinstance(data.get(table, {}), dict):
                raise InputError(f"[{table}] must be a table", path)
        for key, value in data.get("thresholds", {}).items():
            thresholds[key] = _check_value(key, value, path)
            if key not in data.get("sources", {}):
                sources[key] = f"{path.name} (no source given)"
        for key, value in data.get("sources", {}).items():
            sources[key] = str(value)
        for key, value in data.get("severity", {}).items():
            if key not in DEFAULT_SEVERITY:
                raise InputError(f"[severity]: unknown check {key!r} (known: {', '.join(DEFAULT_SEVERITY)})", path)
            if value not in SEVERITIES:
                raise InputError(f"[severity] {key}: must be error, warning or info, got {value!r}", path)
            severity[key] = value
    missing = [k for k in THRESHOLD_TYPES if k not in thresholds]
    if missing:
        raise InputError(f"rule set {name!r} lacks threshold(s) {', '.join(missing)} "
                         f"(extend a built-in: extends = \"{DEFAULT_RULES}\")", layers[-1][0])
    return RuleSet(name, description, press or "FOGRA39", thresholds, sources, severity,
                   tuple(str(p) for p, _ in layers))
