"""The experiment report from a batch's logs alone (see :mod:`replay.report.build`)."""
