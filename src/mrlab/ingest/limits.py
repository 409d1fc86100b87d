"""Input bounds for the parsers: how long a line, how many columns, how deep a JSON record,
how many bytes a compressed upload may inflate to. One frozen value, built from Settings
(`Settings.ingest_limits()`), handed to every parser; the defaults live here only."""

from __future__ import annotations

from dataclasses import dataclass

from mrlab.errors import BadUpload

MiB = 1 << 20


@dataclass(frozen=True)
class Limits:
    """Bounds on one upload's content; each refusal is a BadUpload naming the bound."""

    line_bytes: int = 1 * MiB  # one CSV / JSON Lines data line
    header_bytes: int = 64 * 1024  # the CSV header line
    columns: int = 512  # columns of a table, variables of a .mat file
    json_depth: int = 8  # nesting of one JSON Lines record (a flat record is depth 1)
    decompressed_bytes: int = 1024 * MiB  # zip members together, a .mat, a deflated DICOM
    compression_ratio: float = 100.0  # inflated / stored bytes, enforced above ratio_floor_bytes
    ratio_floor_bytes: int = 64 * MiB  # so a small file of constants is not refused for its ratio

    def __post_init__(self) -> None:
        for name in ("line_bytes", "header_bytes", "columns", "json_depth", "decompressed_bytes", "ratio_floor_bytes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.compression_ratio >= 1:
            raise ValueError(f"compression_ratio must be >= 1, got {self.compression_ratio}")

    def inflate_budget(self, stored_bytes: int) -> int:
        """Most bytes `stored_bytes` of compressed input may inflate to."""
        by_ratio = max(int(self.compression_ratio * stored_bytes), self.ratio_floor_bytes)
        return min(self.decompressed_bytes, by_ratio)

    def check_inflated(self, inflated: int, stored: int, *, file: str, what: str = "content") -> None:
        """BadUpload when `inflated` bytes (so far) from `stored` bytes pass the budget."""
        if inflated > self.decompressed_bytes:
            raise BadUpload(f"{what} inflates past the {self.decompressed_bytes} byte limit "
                            "(MRLAB_MAX_DECOMPRESSED_BYTES)", file=file)
        if inflated > self.inflate_budget(stored):
            raise BadUpload(f"{what} inflates more than {self.compression_ratio:g} times its {stored} stored bytes "
                            "(MRLAB_MAX_COMPRESSION_RATIO): refused as a decompression bomb", file=file)

    def check_ratio(self, inflated: int, stored: int, *, file: str, what: str = "content") -> None:
        """The ratio bound alone, for content that streams (memory bounded by a block) but
        whose CPU time grows with what it inflates to."""
        if inflated > max(int(self.compression_ratio * stored), self.ratio_floor_bytes):
            raise BadUpload(f"{what} inflates more than {self.compression_ratio:g} times its {stored} stored bytes "
                            "(MRLAB_MAX_COMPRESSION_RATIO): refused as a decompression bomb", file=file)

    def check_columns(self, n: int, *, file: str) -> None:
        if n > self.columns:
            raise BadUpload(f"{n} columns, more than the {self.columns} allowed (MRLAB_MAX_COLUMNS)", file=file)


DEFAULT = Limits()
