"""Orchestration at the top of the layers: perception + simulation in one run
(``run``, ``demo``), batches over a dataset (``batch``, :mod:`pipeline.batch`),
perception accuracy over a dataset (``evaluate``), and under :mod:`pipeline.training`
the training-data rendering (with :mod:`sim.synth`) and training scripts. Nothing
below (``sim``, ``perception``, ``replay``) imports it."""
