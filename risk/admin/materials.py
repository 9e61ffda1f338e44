"""Admin of a site's materials: a library material per land-cover class of its raster, with
optional overrides, and the default material (docs/materials.md)."""

from __future__ import annotations

import json

from django import forms
from django.core.exceptions import ValidationError

from risk.sites.models import (
    Site,
)

#: The select value that keeps a class's current custom Material fields (not a preset).
KEEP_CUSTOM = "__custom__"


def _entry_parts(entry) -> tuple[str, str]:
    """(select value, overrides JSON text) of a stored material entry."""
    if entry is None:
        return "", ""
    if isinstance(entry, str):
        return entry, ""
    if isinstance(entry, dict) and "material" in entry:
        overrides = entry.get("overrides") or {}
        return str(entry["material"]), json.dumps(overrides) if overrides else ""
    return KEEP_CUSTOM, ""


class SiteMaterialsForm(forms.Form):
    """One library material per land-cover class of the site's raster (blank: the default
    material), optional overrides of Material fields as JSON, and the default material.
    Built per site by :func:`site_materials_form`; saved all or nothing by
    ``risk.sites.services.site_materials_set``."""

    classes: list[int] = []
    current: dict = {}

    def _overrides(self, name: str, where: str) -> dict:
        text = (self.cleaned_data.get(name) or "").strip()
        if not text:
            return {}
        try:
            value = json.loads(text)
        except ValueError as exc:
            raise ValidationError({name: f"{where}: the overrides are not JSON: {exc}."}) from None
        if not isinstance(value, dict):
            raise ValidationError(
                {name: f"{where}: the overrides must be a JSON object {{field: value}}."}
            )
        return value

    def _entry(self, select: str, overrides: str, where: str, current):
        name = self.cleaned_data.get(select) or ""
        extra = self._overrides(overrides, where)
        if name == KEEP_CUSTOM:
            if extra:
                raise ValidationError(
                    {overrides: f"{where}: overrides apply to a library material; pick one."}
                )
            return current
        if not name:
            if extra:
                raise ValidationError({overrides: f"{where}: pick a material to override."})
            return None
        return {"material": name, "overrides": extra} if extra else name

    def clean(self):
        cleaned = super().clean()
        if self.errors:
            return cleaned
        materials = {}
        for code in self.classes:
            entry = self._entry(
                f"class_{code}",
                f"overrides_{code}",
                f"class {code}",
                (self.current.get("materials") or {}).get(str(code)),
            )
            if entry is not None:
                materials[str(code)] = entry
        from simulator import materials as library

        default = self._entry(
            "default", "default_overrides", "default", self.current.get("default_material")
        )
        if default == library.DEFAULT:
            default = None  # the library's default: nothing stored
        self.materials, self.default_material = materials, default
        return cleaned


def site_materials_form(site: Site, classes: list[int]) -> type:
    """The materials form of ``site``: a select and an overrides field per class present in
    its land-cover raster (``classes``), then the default material; initial values from the
    site's parameters."""
    from simulator import materials as library

    parameters = site.parameters or {}
    stored = {str(k): v for k, v in (parameters.get("materials") or {}).items()}
    presets = [(name, name) for name in library.names()]
    declared = {}

    def select(label, value, blank, help_text):
        choices = ([("", blank)] if blank else []) + presets
        if value == KEEP_CUSTOM:
            choices = [(KEEP_CUSTOM, "keep the current custom Material fields")] + choices
        return forms.ChoiceField(
            label=label, choices=choices, required=False, initial=value, help_text=help_text
        )

    def overrides(label, value):
        return forms.CharField(
            label=label,
            required=False,
            initial=value,
            widget=forms.TextInput(attrs={"size": 60}),
            help_text='Optional JSON of Material fields, e.g. {"rolling_friction": 0.25}.',
        )

    for code in classes:
        value, extra = _entry_parts(stored.get(str(code)))
        current = stored.get(str(code))
        declared[f"class_{code}"] = select(
            f"Class {code}",
            value,
            "(the default material)",
            f"Now: {json.dumps(current) if current is not None else 'the default material'}.",
        )
        declared[f"overrides_{code}"] = overrides(f"Class {code} overrides", extra)
    value, extra = _entry_parts(parameters.get("default_material"))
    declared["default"] = select(
        "Default material",
        value or library.DEFAULT,
        None,
        "Cells of classes without a material, and the whole site without land cover "
        f"(library default: {library.DEFAULT}).",
    )
    declared["default_overrides"] = overrides("Default overrides", extra)
    return type(
        "SiteMaterialsForm",
        (SiteMaterialsForm,),
        {
            **declared,
            "classes": list(classes),
            "current": {
                "materials": stored,
                "default_material": parameters.get("default_material"),
            },
        },
    )
