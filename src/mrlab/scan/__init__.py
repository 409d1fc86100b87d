"""MR image quality from DICOM: SNR (NEMA MS 1, hazen-compatible), distortion, M1-M3 checks.

Pure cores (`phantom`, `snr`, `distortion`, `protocol`, `series`, `checks`, `summary`)
work on numpy arrays and dataclasses; `dicom` is the only module that reads files.
"""
