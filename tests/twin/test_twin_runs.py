"""A twin stored as a run: fitted to a catalogued run, written beside it, linked by
`runs.twin_of`, on the real run's time base, its slaves within the noise of the real ones."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mrlab.services import Services
from mrlab.services.twins import fit_and_store
from mrlab.settings import Settings
from mrlab.store.catalog.runs import get_run
from mrlab.store.runfile import load_run
from mrlab.twin import Unfittable


@pytest.fixture
def services(tmp_path):
    svc = Services(Settings(data_dir=tmp_path / "data", auto_validate=False))
    yield svc
    svc.shutdown()


def test_fit_and_store_links_the_twin(services):
    real_id = services.simulate("trapezoid", seed=4).run_id
    out = fit_and_store(services.catalog, services.store, real_id)
    assert out.run_id == real_id and out.twin_run_id != real_id
    with services.catalog.session() as s:
        twin_row = get_run(s, out.twin_run_id)
        real_row = get_run(s, real_id)
        assert twin_row.twin_of == real_id and twin_row.simulated and twin_row.rig == real_row.rig
        assert "twin" in {t.tag for t in twin_row.tags}
        meta = json.loads(twin_row.metadata_json)
        real = load_run(services.store.local(real_row.mcap_path))
        twin = load_run(services.store.local(twin_row.mcap_path))
    fit = json.loads(meta["twin_fit"])
    assert any(e["name"] == "angulation_coulomb_n" and e["identifiable"] for e in fit["estimates"])
    assert twin.t0_ns == real.t0_ns
    t_r, x_r = real.signal("slave_q1")
    t_t, x_t = twin.signal("slave_q1")
    assert abs(t_t[0] - t_r[0]) < 2e-3 and abs(t_t[-1] - t_r[-1]) < 2e-3
    err = x_t - np.interp(t_t, t_r, x_r)
    assert np.sqrt(np.mean(err ** 2)) < 2e-4  # within the ripple the twin averages out (+-12 % friction)
    assert twin.has("imu_theta") and twin.has("line1")
    d = json.loads(json.dumps(out.to_dict(), allow_nan=False))  # what a fit job stores and `mrlab fit --json` prints
    assert (d["run_id"], d["twin_run_id"]) == (real_id, out.twin_run_id) and d["seconds"] == out.seconds
    assert [e["name"] for e in d["fit"]["estimates"]] == [e.name for e in out.fit.estimates]
    with pytest.raises(Unfittable, match="itself the twin"):
        fit_and_store(services.catalog, services.store, out.twin_run_id)


def test_nightly_report_trends_the_twin(services):
    from mrlab.report.nightly import NightlyOptions, run_nightly

    real_id = services.simulate("trapezoid", seed=5, rig="rig-t").run_id
    fit_and_store(services.catalog, services.store, real_id)
    res = run_nightly(services, NightlyOptions(workers=1, formats=("json", "html")))
    d = res.report.to_dict()
    names = {t["check_id"] for t in d["twin_trends"] if t["rig"] == "rig-t"}
    assert "twin.angulation_coulomb_n" in names and d["twin_drift"] == []
    assert "Digital twin parameters per rig" in res.paths["html"].read_text()
