"""The installed package's version, for file headers, manifests and benchmark records."""

from __future__ import annotations

from importlib import metadata

PACKAGE = "mvoformer"


def package_version() -> str:
    try:
        return metadata.version(PACKAGE)
    except metadata.PackageNotFoundError:  # running from a checkout that is not installed
        return "unknown"
