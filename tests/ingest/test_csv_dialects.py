"""CSV dialects of lab software: semicolon with decimal comma (European locales), tab,
pipe, comma: each ingests to the same SI samples; a bad cell is still named by row and
column; `ingest.dialect.sniff` on its own."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mrlab.errors import BadUpload
from mrlab.ingest.dialect import Dialect, sniff
from mrlab.ingest.meta import RunMeta
from mrlab.services.ingest import Ingestor
from mrlab.store.catalog import Catalog
from mrlab.store.files import LocalStore
from mrlab.store.runfile import load_run
from mrlab.units import PSI_PA


@pytest.fixture
def ingestor(tmp_path):
    store = LocalStore(tmp_path / "data")
    cat = Catalog(f"sqlite:///{tmp_path}/data/catalog.sqlite")
    yield Ingestor(cat, store)
    cat.dispose()


def frame(n: int = 500) -> pd.DataFrame:
    rng = np.random.default_rng(4)
    t = np.arange(n) * 1e-3
    return pd.DataFrame({"t_s": t, "master_q1_mm": np.round(rng.normal(0, 3, n), 4),
                         "slave_q1_mm": np.round(rng.normal(0, 3, n), 4), "line1_psi": np.round(rng.normal(2, 1, n), 3)})


def ingest_text(ingestor, tmp_path, text: str, name: str = "log.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    up = ingestor.accept_path(path)
    res = ingestor.ingest(up, RunMeta(rig="r", clock_epoch_ns=1_700_000_000_000_000_000))
    return load_run(ingestor.store.run_path(res.run_id))


@pytest.mark.parametrize("sep, decimal, name", [
    (";", ",", "export.csv"),  # German/French locale lab software
    (";", ".", "export.csv"),
    ("\t", ",", "export.txt"),
    ("\t", ".", "export.tsv"),
    ("|", ".", "export.csv"),
    (",", ".", "export.csv"),
])  # fmt: skip
def test_dialects_ingest_to_the_same_samples(ingestor, tmp_path, sep, decimal, name):
    df = frame()
    text = df.to_csv(index=False, sep=sep, decimal=decimal, float_format="%.6f")
    if decimal == ",":
        assert "," in text.splitlines()[1] and "." not in text  # really written with decimal commas
    run = ingest_text(ingestor, tmp_path, text, name)
    q1 = run.topics["/slave/actuators"].columns["q1_m"]
    np.testing.assert_allclose(q1, df["slave_q1_mm"].to_numpy() * 1e-3, rtol=0, atol=1e-12)
    p = run.topics["/lines/pressure"].columns["line1_pa"]
    np.testing.assert_allclose(p, df["line1_psi"].to_numpy() * PSI_PA, rtol=1e-12)
    np.testing.assert_allclose(np.diff(run.topics["/slave/actuators"].t_ns), 1_000_000)


def test_a_bad_cell_in_a_decimal_comma_file_is_named(ingestor, tmp_path):
    lines = frame(50).to_csv(index=False, sep=";", decimal=",", float_format="%.4f").splitlines()
    cells = lines[8].split(";")
    cells[2] = "1.5"  # a decimal point in a decimal-comma file
    lines[8] = ";".join(cells)
    with pytest.raises(BadUpload) as e:
        ingest_text(ingestor, tmp_path, "\n".join(lines) + "\n")
    assert e.value.fields["row"] == 8, e.value.fields
    assert e.value.fields["column"] == "slave_q1_mm"
    assert "1.5" in str(e.value)


@pytest.mark.parametrize("header, lines, expected", [
    ("t_s;q1_mm", ["0,001;1,5", "0,002;1,75"], Dialect(";", ",")),
    ("t_s;q1_mm", ["0.001;1.5"], Dialect(";", ".")),
    ("t_s,q1_mm", ["0.001,1.5"], Dialect(",", ".")),
    ("t_s\tq1_mm", ["0,001\t1", "0,002\t2"], Dialect("\t", ",")),
    ("t_s|q1_mm", [], Dialect("|", ".")),
    ("t_s", ["0.1", "0.2"], Dialect(",", ".")),  # one column: nothing to split
    ("t_s;q1_mm", ["1;2", "3;4"], Dialect(";", ".")),  # integers: no decimal mark to judge by
])  # fmt: skip
def test_sniff(header, lines, expected):
    assert sniff(header, lines) == expected
