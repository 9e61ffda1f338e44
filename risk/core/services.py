"""The write helper every service uses: ``full_clean()``, then ``save()`` in a savepoint."""

from __future__ import annotations

from typing import TypeVar

from django.core.exceptions import ValidationError
from django.db import IntegrityError, models, transaction

ModelT = TypeVar("ModelT", bound=models.Model)


def validated_save(instance: ModelT, *, validate_constraints: bool = True) -> ModelT:
    """Validate ``instance`` (``full_clean``) and save it; a database integrity error (a race
    past ``full_clean``'s unique checks) becomes a ``ValidationError`` naming the model."""
    instance.full_clean(validate_constraints=validate_constraints)
    try:
        with transaction.atomic():
            instance.save()
    except IntegrityError as exc:
        raise ValidationError(f"{instance._meta.verbose_name}: {exc}") from exc
    return instance
