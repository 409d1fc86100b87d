"""The layer rules of docs/architecture.md, checked on the source: every import (at the
top or inside a function) is read with `ast`; a core package that imports a framework,
or a package that imports one of a higher layer, fails with the file and line."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "mrlab"

# lowest first; a package may import its own layer and the ones below, never above
LAYERS: dict[str, tuple[str, ...]] = {
    "foundation": ("__init__", "lazy", "progress", "extras", "errors", "extras", "faults", "kinds", "units", "constants", "topic_names", "runmeta", "signals", "schemas"),
    "core": ("kinematics", "sim", "protocols", "validate", "scan", "devices", "twin", "reproduce"),
    "adapters": ("store", "ingest", "replay", "session", "accuracy"),
    "services": ("services", "report", "settings", "settings_env"),
    "edges": ("api", "cli"),
}
RANK = {unit: i for i, units in enumerate(LAYERS.values()) for unit in units}
CORE = set(LAYERS["foundation"]) | set(LAYERS["core"])
FRAMEWORKS = {"fastapi", "starlette", "uvicorn", "pydantic", "pydantic_settings", "sqlalchemy", "alembic",
              "rerun", "rerun_cli", "mcap", "mcap_protobuf", "boto3", "botocore", "distributed", "dask",
              "pyarrow", "pandas", "python_multipart"}
HTTP = {"fastapi", "starlette", "python_multipart"}  # only the API speaks HTTP
# known breaks, each with why; the list only shrinks (an entry no longer found fails too)
KNOWN: dict[tuple[str, str], str] = {}  # (file under src/, imported module) -> why it is allowed for now


def unit_of(path: Path, src: Path = SRC) -> str:
    """The top-level unit a source file belongs to: its package, or the module itself."""
    rel = path.relative_to(src).with_suffix("")
    return rel.parts[0]


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, dotted module) of every absolute import in a file, functions included."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "mrlab":
                out += [(node.lineno, f"mrlab.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, node.module))
    return out


def violations(src: Path = SRC) -> list[str]:
    found = []
    for path in sorted(src.rglob("*.py")):
        unit = unit_of(path, src)
        if "migrations" in path.parts:  # alembic's own scripts, run by alembic
            continue
        where = path.relative_to(src.parent)
        for line, name in imports(path):
            if src == SRC and (str(where), name) in KNOWN:
                continue
            top = name.split(".")[0]
            if top == "mrlab":
                target = name.split(".")[1] if "." in name else "__init__"
                if target == "__version__":
                    target = "__init__"
                if target not in RANK:
                    found.append(f"{where}:{line}: imports {name}, a unit with no layer in LAYERS")
                elif RANK[target] > RANK[unit]:
                    found.append(f"{where}:{line}: {unit} ({_layer(unit)}) imports {name} ({_layer(target)})")
            elif unit in CORE and top in FRAMEWORKS:
                found.append(f"{where}:{line}: core unit {unit} imports the framework {name}")
            elif top in HTTP and unit != "api":
                found.append(f"{where}:{line}: {unit} imports {name}; HTTP lives in api/ only")
    return found


def _layer(unit: str) -> str:
    return next(name for name, units in LAYERS.items() if unit in units)


def test_every_unit_has_a_layer():
    units = {unit_of(p) for p in SRC.rglob("*.py")}
    assert units <= set(RANK), f"place these in LAYERS (and docs/architecture.md): {sorted(units - set(RANK))}"


def test_layers_and_frameworks():
    assert violations() == []


def test_known_breaks_still_exist():
    """A mended break leaves KNOWN, so the exceptions never outlive their reason."""
    for (where, name), why in KNOWN.items():
        assert why and name in {n for _, n in imports(SRC.parent / where)}, f"{where} no longer imports {name}: drop it"


@pytest.mark.parametrize("source, expected", [
    ("import fastapi\n", "core unit kinematics imports the framework fastapi"),
    ("from sqlalchemy import select\n", "core unit kinematics imports the framework sqlalchemy"),
    ("def f():\n    from mrlab.services import Services\n", "kinematics (core) imports mrlab.services (services)"),
    ("from mrlab import api\n", "kinematics (core) imports mrlab.api (edges)"),
])
def test_a_violation_is_found(tmp_path, source, expected):
    """The checker itself: a planted bad import in a core package is reported."""
    fake = tmp_path / "mrlab"
    (fake / "kinematics").mkdir(parents=True)
    (fake / "kinematics" / "bad.py").write_text(source)
    found = violations(fake)
    assert any(expected in v for v in found), found


def test_an_allowed_import_is_not_reported(tmp_path):
    fake = tmp_path / "mrlab"
    (fake / "api").mkdir(parents=True)
    (fake / "api" / "ok.py").write_text("import fastapi\nfrom mrlab.services import Services\nimport numpy\n")
    (fake / "kinematics").mkdir()
    (fake / "kinematics" / "ok.py").write_text("import numpy\nfrom mrlab.errors import MrlabError\n")
    assert violations(fake) == []
