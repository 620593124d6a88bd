"""USD's own validators (``pxr.UsdValidation``) run on a written layer."""

from __future__ import annotations

from pathlib import Path

from pxr import Usd, UsdValidation


def validation_errors(path: str | Path, *, include_warnings: bool = False) -> list[str]:
    """Messages of every registered validator's errors (and warnings) on the composed stage."""
    registry = UsdValidation.ValidationRegistry()
    validators = registry.GetOrLoadAllValidators()
    context = UsdValidation.ValidationContext(validators)
    stage = Usd.Stage.Open(str(path))
    wanted = {UsdValidation.ValidationErrorType.Error}
    if include_warnings:
        wanted.add(UsdValidation.ValidationErrorType.Warn)
    out = []
    for err in context.Validate(stage):
        if err.GetType() in wanted:
            out.append(f"{err.GetValidator().GetMetadata().name if err.GetValidator() else '?'}: {err.GetMessage()}")
    return out
