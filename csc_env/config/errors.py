"""The config error and its one message format, shared by every config schema of the project."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ValidationError

__all__ = ["ConfigError", "format_validation_error"]


class ConfigError(ValueError):
    """A configuration value is missing, unknown, malformed or out of range."""


def _field_bounds(root: Any, loc: tuple) -> dict:
    """Both bounds (``ge``/``gt``/``le``/``lt``) declared on the field at a validation path."""
    model: Any = root
    info = None
    for part in loc:
        if isinstance(part, int) or model is None:
            continue
        fields = getattr(model, "model_fields", None)
        if not fields or part not in fields:
            return {}
        info = fields[part]
        ann = info.annotation
        model = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    out = {}
    for m in getattr(info, "metadata", ()):
        for key in ("ge", "gt", "le", "lt"):
            if getattr(m, key, None) is not None:
                out[key] = getattr(m, key)
    return out


def format_validation_error(err: ValidationError, model: Any, what: str = "csc-env config") -> str:
    """A pydantic error as the project's config message: ``invalid <what>: <dotted.field>: <why>
    (allowed range [lo, hi]), got <value>``, one line per error (one line in the usual case).

    Args:
        err: the error of ``model.model_validate``.
        model: the root model validated (its fields give both bounds of a range error).
        what: the name of the file kind in the message (``csc-env config``, ``training config``).
    """
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "<root>"
        msg = e["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        if e["type"] == "extra_forbidden":
            msg = "unknown key"
        ctx = e.get("ctx") or {}
        if "ge" in ctx or "gt" in ctx or "le" in ctx or "lt" in ctx:
            bounds = _field_bounds(model, e["loc"]) or ctx
            lo = f"[{bounds['ge']}" if "ge" in bounds else (f"({bounds['gt']}" if "gt" in bounds else "(-inf")
            hi = f"{bounds['le']}]" if "le" in bounds else (f"{bounds['lt']})" if "lt" in bounds else "inf)")
            msg = f"{msg} (allowed range {lo}, {hi})"
        inp = e.get("input")
        shown = "" if e["type"] == "extra_forbidden" or isinstance(inp, dict) else f", got {inp!r}"
        lines.append(f"{loc}: {msg}{shown}")
    if len(lines) == 1:  # the usual case: one line naming the field
        return f"invalid {what}: {lines[0]}"
    return f"invalid {what}:\n  " + "\n  ".join(lines)
