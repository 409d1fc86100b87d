"""The kind modules of the accuracy suite, found by discovery: every module of this
package that defines both `cases()` and `generate(case)` contributes its cases."""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import replace
from types import ModuleType

import mrlab.accuracy as pkg
from mrlab.accuracy.case import Case, Sample


def kind_modules() -> dict[str, ModuleType]:
    """{module name: module} of every kind module, in name order."""
    out: dict[str, ModuleType] = {}
    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        mod = importlib.import_module(f"{pkg.__name__}.{info.name}")
        if callable(getattr(mod, "cases", None)) and callable(getattr(mod, "generate", None)):
            out[mod.__name__] = mod
    return out


def all_cases(*, quick_only: bool = False, kinds: set[str] | None = None) -> list[Case]:
    """Every case of every kind module (the bounded grid only with `quick_only`);
    `kinds` keeps the cases uploaded as those kinds. Names must be unique."""
    out: list[Case] = []
    seen: dict[str, str] = {}
    for name, mod in kind_modules().items():
        for c in mod.cases():
            if quick_only and not c.quick:
                continue
            if kinds is not None and c.kind not in kinds:
                continue
            if c.name in seen:
                raise ValueError(f"accuracy case name {c.name!r} is given by {seen[c.name]} and {name}")
            seen[c.name] = name
            out.append(replace(c, module=name))
    return out


def generate(case: Case) -> Sample:
    """The log of one case, from the kind module that owns it."""
    mods = kind_modules()
    if case.module not in mods:
        raise ValueError(f"case {case.name!r}: no kind module {case.module!r}")
    return mods[case.module].generate(case)
