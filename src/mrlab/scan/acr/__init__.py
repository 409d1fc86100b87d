"""hazen 2.0.0's ACR phantom tasks on numpy arrays: mask and centre (`mask`), geometric
accuracy (`geometry`), uniformity (`uniformity`), ghosting (`ghosting`) and the series
pipeline with the ACR SNR (`analysis`). DICOM reading stays in `mrlab.scan.dicom`."""
