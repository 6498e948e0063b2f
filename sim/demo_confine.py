"""Confinement checks ``sim.dataset.load_demos`` runs on a demo file before reading any data.

A demo file must be self-contained and honest about its size:

- the path is a regular file, never a symbolic link (checked with ``lstat``);
- no external links, no soft links, no object reachable under two names (hard-link aliases and
  cycles), no named datatypes: only groups and datasets;
- no dataset with external raw storage (``external=``) or a virtual layout (VDS), both of which
  make HDF5 read other local files;
- only plain numeric, bool and fixed-length byte-string dtypes;
- every dataset's declared size is bounded before it is read: at most ``MAX_ROWS`` rows, and an
  uncompressed dataset must store all the bytes it declares (a sparse dataset, whose unwritten
  chunks read back as fill values, is refused); a compressed one may declare at most
  ``MAX_COMPRESSION_RATIO`` times what it stores. So reading costs memory in proportion to the
  file's size on disk.

Failures raise ``DemoFileError`` naming the file and the member. This module never imports
MuJoCo or anything outside ``sim``.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import h5py
import numpy as np

from sim.demo_errors import DemoFileError

MAX_ROWS = 10_000_000
"""Most samples (rows) any dataset may declare: hours of recording at the record rate."""
MAX_COMPRESSION_RATIO = 200
"""Declared bytes per stored byte allowed for a compressed (gzip, lzf, ...) dataset."""
_PLAIN_FILTERS = frozenset({h5py.h5z.FILTER_FLETCHER32, h5py.h5z.FILTER_SHUFFLE})
"""Filters that do not shrink data: a dataset with only these stores what it declares."""
_DTYPE_KINDS = frozenset("biufS")


def check_path(path: Path) -> None:
    """Refuse a symbolic link or anything but a regular file at ``path`` (link not followed)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        raise DemoFileError(path, "no such file") from None
    if stat.S_ISLNK(st.st_mode):
        raise DemoFileError(path, "is a symbolic link; demo files are never followed through links")
    if not stat.S_ISREG(st.st_mode):
        raise DemoFileError(path, "is not a regular file")


def check_file(path: Path, f: h5py.File) -> None:
    """Walk every link of ``f`` without resolving any and check each object (module docstring)."""
    _walk(path, f, "")


def _walk(path: Path, group: h5py.Group, prefix: str) -> None:
    for name in group:
        where = f"{prefix}{name}"
        link = group.get(name, getlink=True)
        if isinstance(link, h5py.ExternalLink):
            raise DemoFileError(path, f"'{where}' is an external link (to {link.filename!r})")
        if isinstance(link, h5py.SoftLink):
            raise DemoFileError(path, f"'{where}' is a soft link (to {link.path!r})")
        if not isinstance(link, h5py.HardLink):
            raise DemoFileError(path, f"'{where}' is a link of unknown kind")
        obj = group[name]
        if h5py.h5o.get_info(obj.id).rc != 1:
            raise DemoFileError(path, f"'{where}' is reachable under more than one name")
        if isinstance(obj, h5py.Group):
            _walk(path, obj, f"{where}/")
        elif isinstance(obj, h5py.Dataset):
            _check_dataset(path, obj, where)
        else:
            raise DemoFileError(path, f"'{where}' is a {type(obj).__name__}, not a group/dataset")


def _check_dataset(path: Path, ds: h5py.Dataset, where: str) -> None:
    if ds.is_virtual:
        raise DemoFileError(path, f"'{where}' is a virtual dataset (it reads other files)")
    dcpl = ds.id.get_create_plist()
    if dcpl.get_external_count() > 0:
        raise DemoFileError(path, f"'{where}' uses external storage (raw data in another file)")
    if ds.dtype.kind not in _DTYPE_KINDS or ds.dtype.fields is not None:
        raise DemoFileError(path, f"'{where}' has dtype {ds.dtype}; expected numbers or bytes")
    shape = ds.shape or ()
    if shape and shape[0] > MAX_ROWS:
        raise DemoFileError(path, f"'{where}' declares {shape[0]} rows (at most {MAX_ROWS})")
    declared = int(np.prod(shape, dtype=object)) * ds.dtype.itemsize
    stored = int(ds.id.get_storage_size())
    filters = {dcpl.get_filter(i)[0] for i in range(dcpl.get_nfilters())}
    if filters <= _PLAIN_FILTERS:
        if stored < declared:
            raise DemoFileError(
                path,
                f"'{where}' declares shape {shape} ({declared} bytes) but stores only {stored}"
                " bytes (sparse or unwritten data)",
            )
    elif declared > MAX_COMPRESSION_RATIO * max(stored, 1):
        raise DemoFileError(
            path,
            f"'{where}' declares {declared} bytes from {stored} compressed bytes"
            f" (more than {MAX_COMPRESSION_RATIO}x)",
        )
