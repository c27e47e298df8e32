"""Suite-wide settings: generated code (compiled fault expressions) goes to a temporary folder."""

import os

import pytest


@pytest.fixture(autouse=True, scope="session")
def _generated_code_in_a_temporary_folder(tmp_path_factory):
    """``FUZZYFTC_CACHE_DIR`` for the whole session (CLI subprocesses inherit it): tests write only
    to temporary folders."""
    previous = os.environ.get("FUZZYFTC_CACHE_DIR")
    os.environ["FUZZYFTC_CACHE_DIR"] = str(tmp_path_factory.mktemp("fuzzyftc-cache"))
    yield
    if previous is None:
        os.environ.pop("FUZZYFTC_CACHE_DIR", None)
    else:
        os.environ["FUZZYFTC_CACHE_DIR"] = previous
