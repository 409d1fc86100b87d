"""Spec validation: versioned spec files, pure checks over run columns, traceable verdicts."""
