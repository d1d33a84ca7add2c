"""Pydantic models that refuse in the project's errors: building one directly with a bad field
(``Body(mass=-1)``, ``Wind(turbulence="x")``) raises an ``InputError`` on one line instead of
pydantic's many-line ``ValidationError``."""

from __future__ import annotations

from pydantic import BaseModel, ValidationError

from .errors import InputError

__all__ = ["RefusingMeta", "validation_line"]


def validation_line(origin: str, e: ValidationError) -> str:
    """One line for a ``ValidationError``: ``origin: field.path: reason (got value); ...``."""
    parts = []
    for err in e.errors()[:3]:
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        msg = err["msg"].removeprefix("Value error, ")
        val = err.get("input")
        if err["type"] not in ("value_error", "missing") and isinstance(val, (int, float, str, bool)):
            msg += f" (got {repr(val)[:40]})"
        parts.append(f"{loc}: {msg}")
    more = f" (and {e.error_count() - 3} more)" if e.error_count() > 3 else ""
    return f"{origin}: " + "; ".join(parts) + more


class RefusingMeta(type(BaseModel)):
    """Metaclass of the description and configuration models.  Only a direct call of the class
    is wrapped: ``model_validate`` and the validation of nested models stay pydantic's own.  A
    class may define ``_refusal(cls, e) -> Exception`` to choose the error (``DescriptionError``)."""

    def __call__(cls, *args, **kwargs):
        try:
            return super().__call__(*args, **kwargs)
        except ValidationError as e:
            make = getattr(cls, "_refusal", None)
            raise (make(e) if make is not None else InputError(validation_line(cls.__name__, e))) from None
