"""What a start-up recovered (`Services.startup`): each list names what was found and
done, so the service can log it and the tests can check it. Every step is also a line
of `recovery.log` (`Services._record_recovery`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field


@dataclass(frozen=True)
class Recovery:
    """One start-up's recovery: partial temp files removed (`cleaned`, their names),
    files no catalog row named (`orphans`, store keys) and where they went
    (`quarantined`), upload objects the bucket sweep removed, interrupted jobs run again
    (`resumed_jobs`) or given up (`gave_up_jobs`, job ids), and the runs of killed live
    sessions catalogued (`recovered_sessions`, run ids)."""

    cleaned: list[str] = field(default_factory=list)
    orphans: list[str] = field(default_factory=list)
    quarantined: list[str] = field(default_factory=list)
    removed_upload_objects: list[str] = field(default_factory=list)
    resumed_jobs: list[str] = field(default_factory=list)
    gave_up_jobs: list[str] = field(default_factory=list)
    recovered_sessions: list[str] = field(default_factory=list)

    @property
    def anything(self) -> bool:
        """Whether there was anything to recover."""
        return any(asdict(self).values())

    def as_dict(self) -> dict[str, list[str]]:
        """The lists by name (the log line, JSON)."""
        return asdict(self)
