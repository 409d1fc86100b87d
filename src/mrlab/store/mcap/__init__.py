"""MCAP run files: a vectorised streaming writer, indexed windowed reads, integrity
checks and recovery, and rewriting of rig-written MCAP into run files."""

from mrlab.store.mcap.writer import RunMcapWriter

__all__ = ["RunMcapWriter"]
