"""The installed package's version (a leaf module: nothing in it imports the project)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("mdof-active-control")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+local"
