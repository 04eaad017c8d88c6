"""numba's `njit`, for every compiled kernel (sim/kernels.py, ais_runtime/kernels.py), with its disk cache
made to survive damage.

Every kernel is compiled with cache=True: numba keeps an index (.nbi) and the machine code (.nbc) per
function next to the module or under NUMBA_CACHE_DIR, and unpickles them on the first call. A damaged
entry (a file cut short, garbage, an empty file: a full disk, a killed process, another tool) made that
first call raise UnpicklingError or EOFError from deep inside numba. Here, once per process, numba's
cache reader treats such an entry as missing: the kernel compiles afresh and numba writes the entry
again; one line on stderr (the first damaged entry, once a process) says so.
"""

from __future__ import annotations

import os
import sys

from numba import njit  # noqa: F401  (re-exported: the kernels import it from here)
from numba.core import caching

from seeds.errors import one_line

_said = False


def _damaged(path: str, err: Exception) -> None:
    global _said
    if not _said:
        _said = True
        try:
            print(one_line(f"seedtool: damaged numba cache entries in {os.path.dirname(path)} (first "
                           f"{os.path.basename(path)}: {type(err).__name__}); compiling them afresh"),
                  file=sys.stderr, flush=True)
        except OSError:
            pass


def _tolerate_damage(cls=caching.IndexDataCacheFile) -> None:
    if getattr(cls, "_damage_tolerated", False):
        return
    load_index, load_data = cls._load_index, cls._load_data

    def _load_index(self):
        try:
            return load_index(self)
        except OSError:
            raise
        except Exception as err:  # anything unpickling garbage can raise
            _damaged(self._index_path, err)
            return {}  # an empty index: every overload compiles, and saving writes the index anew

    def _load_data(self, name):
        try:
            return load_data(self, name)
        except OSError:
            raise
        except Exception as err:
            _damaged(self._data_path(name), err)
            raise OSError(f"damaged cache entry {name}") from None  # numba's load() takes OSError as "not there"

    cls._load_index, cls._load_data = _load_index, _load_data
    cls._damage_tolerated = True


_tolerate_damage()
