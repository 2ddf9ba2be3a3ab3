"""The tiny stereo recording of the perception tests, for the pipeline's runs."""

from tests.perception.conftest import tiny_recording  # noqa: F401
