# Copyright 2026 plow_slip_ros maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""Where numba caches this package's compiled kernels (model/ and sim/ share it).

Every kernel is compiled with ``cache=True``. Numba writes its cache next to the source file
(``__pycache__``) when that folder is writable; otherwise (a read-only site-packages, a colcon
install space owned by another user) :class:`PackageCacheLocator` puts it under
``$XDG_CACHE_HOME/plow_slip_ros/numba`` (``~/.cache/...`` without XDG_CACHE_HOME); a
``NUMBA_CACHE_DIR`` set by the user takes precedence over both. :func:`register_locator` adds
the locator to numba's list once (the kernel modules call it on import).
"""
from __future__ import annotations

import os
from pathlib import Path

import numba.core.caching as numba_caching

# public names since numba 0.6x; the same classes had a leading underscore before
CacheImpl = getattr(numba_caching, 'CacheImpl', None) or getattr(numba_caching, '_CacheImpl')
InTreeCacheLocator = (getattr(numba_caching, 'InTreeCacheLocator', None)
                      or getattr(numba_caching, '_InTreeCacheLocator'))
UserWideCacheLocator = (getattr(numba_caching, 'UserWideCacheLocator', None)
                        or getattr(numba_caching, '_UserWideCacheLocator'))

PACKAGE_DIR = str(Path(__file__).resolve().parent)


def cache_home() -> Path:
    """The user's cache folder of this package's kernels: $XDG_CACHE_HOME/plow_slip_ros/numba."""
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return Path(base) / 'plow_slip_ros' / 'numba'


class PackageCacheLocator(UserWideCacheLocator):
    """Numba cache locator for this package's files when their own folder is not writable.

    Tried after numba's in-tree locator (``__pycache__`` next to the source), so it serves
    only a read-only installation; the cache goes to :func:`cache_home`.
    """

    def __init__(self, py_func, py_file) -> None:
        """Place the cache of ``py_file`` under :func:`cache_home`."""
        super().__init__(py_func, py_file)
        self._cache_path = os.path.join(str(cache_home()),
                                        self.get_suitable_cache_subpath(py_file))

    @classmethod
    def from_function(cls, py_func, py_file):
        """A locator for functions of this package only (None for any other file)."""
        if not os.path.abspath(py_file).startswith(PACKAGE_DIR + os.sep):
            return None
        return super().from_function(py_func, py_file)


def register_locator() -> None:
    """Put :class:`PackageCacheLocator` right after numba's in-tree locator (once)."""
    classes = CacheImpl._locator_classes
    if PackageCacheLocator not in classes:
        classes.insert(classes.index(InTreeCacheLocator) + 1, PackageCacheLocator)
