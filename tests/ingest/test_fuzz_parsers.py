"""Fuzzing the parsers with hypothesis: whatever the bytes, ingest either makes a run or
raises an mrlab error naming the reason (never another exception), and a failed ingest
leaves no file behind."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mrlab.api.problem_types import status_of
from mrlab.errors import MrlabError
from mrlab.ingest.meta import RunMeta
from mrlab.services.ingest import Ingestor
from mrlab.store.catalog import Catalog
from mrlab.store.files import LocalStore
from tests.helpers import bench_csv

FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def ingestor(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    cat = Catalog(f"sqlite:///{d}/c.sqlite")
    yield Ingestor(cat, LocalStore(d / "data"))
    cat.dispose()


def attempt(ingestor, data: bytes, name: str) -> None:
    p = ingestor.store.temp_path("-" + name)
    p.write_bytes(data)
    try:
        up = ingestor.accept(p, filename=name, content_type=None)
    except MrlabError as exc:
        assert exc.detail
        return
    try:
        ingestor.ingest(up, RunMeta(rig="fuzz"), recover=True)
    except MrlabError as exc:
        assert exc.detail and status_of(exc) < 500
        ingestor.discard(up)
    assert not list(ingestor.store.tmp_dir.iterdir())


CSV_TOKENS = st.sampled_from(["t_s", "slave_q1_mm", "line1_psi", "imu_qw", "x", ",", "\n", "0", "1.5", "-2e3",
                              "nan", "", " ", '"', "abc", "1e400", "0.001", "\r\n", "\t", "t_ms"])


@FUZZ
@given(st.lists(CSV_TOKENS, max_size=80).map("".join))
def test_csv_like_text(ingestor, text):
    attempt(ingestor, text.encode(), "f.csv")


@FUZZ
@given(st.binary(max_size=2000), st.sampled_from(["f.csv", "f.jsonl", "f.parquet", "f.mat", "f.mcap", "f.bin"]))
def test_random_bytes(ingestor, data, name):
    attempt(ingestor, data, name)


@pytest.fixture(scope="module")
def valid_mcap(ingestor, tmp_path_factory):
    p = tmp_path_factory.mktemp("mc") / "ok.csv"
    p.write_bytes(bench_csv(400))
    res = ingestor.ingest(ingestor.accept_path(p), RunMeta(rig="seed"))
    return ingestor.store.run_path(res.run_id).read_bytes()


@FUZZ
@given(st.data())
def test_mutated_mcap(ingestor, valid_mcap, data):
    blob = bytearray(valid_mcap)
    for _ in range(data.draw(st.integers(1, 8))):
        i = data.draw(st.integers(0, len(blob) - 1))
        blob[i] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(8, len(blob)))
    attempt(ingestor, bytes(blob[:cut]), "m.mcap")
