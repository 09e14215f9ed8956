"""Demonstration data: the versioned on-disk format, its validation and importers."""

from flair_lib.base.files import sha256_file
from flair_lib.data.flair_pickle import SafeUnpickler, import_flair_pickle, safe_load_pickle
from flair_lib.data.format import DataFormatError, DemoSet, load_demoset, read_manifest, save_demoset

__all__ = [
    "DataFormatError", "DemoSet", "SafeUnpickler", "import_flair_pickle", "load_demoset",
    "read_manifest", "safe_load_pickle", "save_demoset", "sha256_file",
]
