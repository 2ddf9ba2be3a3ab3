"""Training data and training scripts, apart from inference: frames and crops
rendered with :mod:`sim.synth` and our mini PyBullet scene, the segmenter's and the
filling classifier's reproducible training (weights land in ``perception/models/``)."""
