"""The layer rules of docs/architecture.md, checked on the source: every import (at the
top or inside a function) is read with `ast`; a core package that imports a framework,
or a package that imports one of a higher layer, fails with the file and line. SQL lives
in the catalog's repositories (`store/catalog/`): a module elsewhere that imports
SQLAlchemy's query constructs or executes a statement fails too."""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "mrlab"

# lowest first; a package may import its own layer and the ones below, never above
LAYERS: dict[str, tuple[str, ...]] = {
    "foundation": ("__init__", "lazy", "progress", "readahead", "extras", "errors", "extras", "faults", "kinds", "units", "constants", "topic_names", "runmeta", "signals", "schemas"),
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


# outside store/catalog/ a module may name a session type and catch the driver's errors, no more
SQL_ALLOWED_IMPORTS = {"sqlalchemy.exc": None, "sqlalchemy.orm": {"Session"}}
SQL_CALLS = {"execute", "exec_driver_sql", "query"}  # a statement run on a session or connection
ORM_CALLS = {"get", "add", "merge"}  # a session's row operations: s.get(Run, id), s.add(Run(...)), s.merge(Row(...))
TABLE_MODULES = {"mrlab.store.catalog.tables", "mrlab.store.catalog.report_tables"}


def sql_outside_catalog(src: Path = SRC) -> list[str]:
    """Where a module outside store/catalog/ (and alembic's migrations) builds or runs SQL
    (there are no known exceptions left: every query is a repository function)."""
    found = []
    for path in sorted(src.rglob("*.py")):
        rel = path.relative_to(src)
        if rel.parts[:2] == ("store", "catalog") or "migrations" in rel.parts:
            continue
        where = str(path.relative_to(src.parent))
        tree = ast.parse(path.read_text(), str(path))
        tables = {a.asname or a.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                  and node.module in TABLE_MODULES for a in node.names}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "sqlalchemy" and a.name != "sqlalchemy.exc"
                                                    for a in node.names):
                found.append(f"{where}:{node.lineno}: imports sqlalchemy; SQL lives in store/catalog/")
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "sqlalchemy":
                allowed = SQL_ALLOWED_IMPORTS.get(node.module or "", set())
                names = {a.name for a in node.names}
                if node.module not in SQL_ALLOWED_IMPORTS or (allowed is not None and not names <= allowed):
                    found.append(f"{where}:{node.lineno}: imports {', '.join(sorted(names))} from {node.module}; "
                                 "SQL lives in store/catalog/")
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in SQL_CALLS:
                found.append(f"{where}:{node.lineno}: .{node.func.attr}(...) runs a statement; SQL lives in store/catalog/")
            elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in ORM_CALLS
                  and node.args and _names_table(node.args[0], tables)):
                found.append(f"{where}:{node.lineno}: .{node.func.attr}(...) of a catalog table; SQL lives in store/catalog/")
    return found


def _names_table(arg: ast.expr, tables: set[str]) -> bool:
    """`Run` (a table class) or `Run(...)` (a new row of one)."""
    if isinstance(arg, ast.Call):
        arg = arg.func
    return isinstance(arg, ast.Name) and arg.id in tables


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


def test_sql_only_in_the_catalog():
    assert sql_outside_catalog() == []


@pytest.mark.parametrize("source, expected", [
    ("from sqlalchemy import select\n", "imports select from sqlalchemy"),
    ("import sqlalchemy as sa\n", "imports sqlalchemy"),
    ("from sqlalchemy.orm import selectinload\n", "imports selectinload from sqlalchemy.orm"),
    ("def f(s):\n    return s.execute('SELECT 1')\n", ".execute(...) runs a statement"),
    ("from mrlab.store.catalog.tables import Run\ndef f(s):\n    return s.get(Run, 'r')\n", ".get(...) of a catalog table"),
    ("from mrlab.store.catalog.tables import Upload as U\ndef f(s):\n    s.add(U(id='u'))\n", ".add(...) of a catalog table"),
    ("from mrlab.store.catalog.report_tables import NightlyReport\ndef f(s, r):\n    s.merge(NightlyReport(date=r))\n",
     ".merge(...) of a catalog table"),
])
def test_sql_outside_the_catalog_is_found(tmp_path, source, expected):
    fake = tmp_path / "mrlab"
    (fake / "services").mkdir(parents=True)
    (fake / "services" / "bad.py").write_text(source)
    found = sql_outside_catalog(fake)
    assert any(expected in v for v in found), found


def test_sql_in_the_catalog_and_session_types_elsewhere_pass(tmp_path):
    fake = tmp_path / "mrlab"
    (fake / "store" / "catalog").mkdir(parents=True)
    (fake / "store" / "catalog" / "repo.py").write_text("from sqlalchemy import select\ndef f(s):\n    return s.execute(select(1))\n")
    (fake / "services").mkdir()
    (fake / "services" / "ok.py").write_text("from sqlalchemy.orm import Session\nfrom sqlalchemy.exc import DBAPIError\n")
    assert sql_outside_catalog(fake) == []


# an import inside a function says why it is not at the top (docs/architecture.md, "Imports")
DEFERRED = re.compile(r"#\s*deferred:\s*(\S.*)$")


def undeclared_deferred_imports(src: Path = SRC) -> list[str]:
    """Every import inside a function (any module under src/) without a trailing
    `# deferred: <reason>` comment on one of its lines."""
    found = []
    for path in sorted(src.rglob("*.py")):
        text = path.read_text()
        comments = {tok.start[0]: tok.string for tok in tokenize.generate_tokens(io.StringIO(text).readline)
                    if tok.type == tokenize.COMMENT}
        where = path.relative_to(src.parent)
        seen: set[int] = set()
        for fn in ast.walk(ast.parse(text, str(path))):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in seen:
                    seen.add(id(node))
                    span = range(node.lineno, (node.end_lineno or node.lineno) + 1)
                    if not any(DEFERRED.search(comments.get(i, "")) for i in span):
                        found.append(f"{where}:{node.lineno}: import inside {fn.name}() without `# deferred: <reason>`")
    return found


def test_every_import_inside_a_function_says_why():
    assert undeclared_deferred_imports() == []


@pytest.mark.parametrize("source, bad", [
    ("def f():\n    import json\n", True),
    ("def f():\n    import json  # lazy\n", True),
    ("def f():\n    import json  # deferred:\n", True),  # a reason is required
    ("async def f():\n    if True:\n        from mrlab.scan import x\n", True),
    ("class C:\n    def m(self):\n        from os import path\n", True),
    ("def f():\n    import boto3  # deferred: optional extra s3\n", False),
    ("def f():\n    from mrlab.services import (\n        Services,  # deferred: start-up of mrlab runs\n    )\n", False),
    ("import json\n\n\ndef f():\n    return json\n", False),
])
def test_an_undeclared_deferred_import_is_found(tmp_path, source, bad):
    fake = tmp_path / "mrlab"
    (fake / "store").mkdir(parents=True)
    (fake / "store" / "m.py").write_text(source)
    found = undeclared_deferred_imports(fake)
    assert bool(found) == bad, found
    assert all("store/m.py:" in f and "deferred" in f for f in found)
