"""The demonstrations: one HDF5 file per episode, the collection, the training samples (1 kHz ->
100 Hz, normalisation, ACT chunks), augmentation, and LeRobotDataset v3.0."""
