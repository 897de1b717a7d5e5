"""The installed package imports from site-packages, not the source tree."""
import pathlib

import tvset


def test_imports_installed_package() -> None:
    path = pathlib.Path(tvset.__file__).resolve()
    assert "site-packages" in path.parts, path
    assert tvset.__version__ == "0.1.0"
