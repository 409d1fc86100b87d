"""Every tabular format ingests to the same SI samples that were written (property test)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import scipy.io
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mrlab.ingest.columns import Profile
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


def write(df: pd.DataFrame, path, fmt: str) -> None:
    if fmt == "csv":
        df.to_csv(path, index=False, float_format="%.17g")
    elif fmt == "parquet":
        df.to_parquet(path, index=False)
    elif fmt == "jsonl":
        path.write_text("".join(json.dumps(r) + "\n" for r in df.to_dict(orient="records")))
    elif fmt == "mat":
        scipy.io.savemat(path, {c: df[c].to_numpy() for c in df.columns})


def ingest(ingestor, tmp_path, df, fmt, profile=None, name=None):
    path = tmp_path / (name or f"log.{fmt}")
    write(df, path, fmt)
    up = ingestor.accept_path(path)
    res = ingestor.ingest(up, RunMeta(rig="r", clock_epoch_ns=1_700_000_000_000_000_000), profile=profile)
    return load_run(ingestor.store.run_path(res.run_id))


finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    fmt=st.sampled_from(["csv", "parquet", "jsonl", "mat"]),
    steps=st.lists(st.integers(min_value=1, max_value=10**7), min_size=1, max_size=40),
    data=st.data(),
)
def test_ingest_then_read_back_returns_the_same_samples(ingestor, tmp_path_factory, fmt, steps, data):
    tmp = tmp_path_factory.mktemp("rt")
    n = len(steps)
    t_ns = np.cumsum(np.array(steps, dtype=np.int64))
    q1_mm = np.array(data.draw(st.lists(finite, min_size=n, max_size=n)))
    p_psi = np.array(data.draw(st.lists(finite, min_size=n, max_size=n)))
    df = pd.DataFrame({"t_ns": t_ns, "slave_q1_mm": q1_mm, "line2_psi": p_psi})
    run = ingest(ingestor, tmp, df, fmt)
    t_s, q1 = run.signal("slave_q1")
    np.testing.assert_array_equal(run.topics["/slave/actuators"].t_ns, t_ns + 1_700_000_000_000_000_000)
    np.testing.assert_array_equal(q1, q1_mm * 1e-3)
    np.testing.assert_array_equal(run.signal("line2")[1], p_psi * PSI_PA)
    assert set(run.topics["/slave/actuators"].columns) == {"q1_m"}  # absent fields pruned
    assert not run.has("slave_q2")


def test_a_rig_profile_maps_other_column_names(ingestor, tmp_path):
    df = pd.DataFrame({"Time [ms]": [0.0, 1.0, 2.0], "Master 1 (mm)": [1.0, 2.0, 3.0], "P1": [1.0, 2.0, 3.0], "Comment": [0, 0, 0]})
    profile = Profile.parse(b"""
name = "rig-b"
ignore = ["Comment"]
[columns]
"Time [ms]" = "t_ms"
"Master 1 (mm)" = "master_q1_mm"
"P1" = { signal = "line1", unit = "kPa" }
""", "rig-b.toml")
    run = ingest(ingestor, tmp_path, df, "csv", profile=profile)
    t_s, q = run.signal("master_q1")
    np.testing.assert_allclose(t_s, [0, 0.001, 0.002])
    np.testing.assert_allclose(q, [1e-3, 2e-3, 3e-3])
    np.testing.assert_allclose(run.signal("line1")[1], [1e3, 2e3, 3e3])


def test_absolute_unix_times_are_kept(ingestor, tmp_path):
    df = pd.DataFrame({"t_s": [1.7e9, 1.7e9 + 0.5], "slave_z_mm": [0.0, 1.0]})
    run = ingest(ingestor, tmp_path, df, "csv")
    assert run.topics["/slave/actuators"].t_ns[0] == 1_700_000_000_000_000_000


def test_long_csv_streams_in_blocks_with_correct_row_numbers(ingestor, tmp_path):
    from mrlab.errors import BadUpload

    n = 400_000  # more than one 8 MiB parser block
    t = np.arange(n) / 1000.0
    t[350_000] = t[349_999]
    df = pd.DataFrame({"t_s": t, "slave_q1_mm": np.zeros(n)})
    with pytest.raises(BadUpload) as err:
        ingest(ingestor, tmp_path, df, "csv")
    assert err.value.context["row"] == 350_001 and "duplicate" in err.value.reason
