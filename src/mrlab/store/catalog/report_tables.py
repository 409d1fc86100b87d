"""Catalog table of nightly validation reports: one row per report date (UTC), with its
counts, the spec it was judged under and the checks failing (for 'newly failing' next
time). The files themselves live under `<data_dir>/reports/<date>.{html,json,xml}`."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import Boolean, DateTime, Integer, String, Text
from sqlalchemy.orm import Mapped, mapped_column

from mrlab.store.catalog.tables import Base, utcnow


class NightlyReport(Base):
    """One nightly report; re-running a date replaces its row and files."""

    __tablename__ = "reports"

    date: Mapped[str] = mapped_column(String(10), primary_key=True)  # YYYY-MM-DD
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)
    spec_version: Mapped[str] = mapped_column(String(32))
    spec_digest: Mapped[str] = mapped_column(String(64))
    n_runs: Mapped[int] = mapped_column(Integer, default=0)
    n_validated: Mapped[int] = mapped_column(Integer, default=0)
    n_pass: Mapped[int] = mapped_column(Integer, default=0)
    n_fail: Mapped[int] = mapped_column(Integer, default=0)
    n_inconclusive: Mapped[int] = mapped_column(Integer, default=0)
    n_errors: Mapped[int] = mapped_column(Integer, default=0)
    n_regressions: Mapped[int] = mapped_column(Integer, default=0)
    regression: Mapped[bool] = mapped_column(Boolean, default=False)
    formats: Mapped[str] = mapped_column(String(64))  # comma list of html, json, junit
    failing_json: Mapped[str] = mapped_column(Text, default="[]")  # [[rig, check_id], ...]
