"""mypyc's class markers (:mod:`accompany_ros.core._compiled`) without needing mypy_extensions
at run time: mypyc reads them from the source; run as plain Python they do nothing.

The step's stateful classes carry ``@mypyc_attr(serializable=True,
allow_interpreted_subclasses=True)`` so that ``copy.deepcopy`` (the Table 4 trials'
snapshots) copies them compiled as it does plain (mypyc's copy needs both); its frozen
value types that state holds (Pose, PersonState) return themselves from ``__deepcopy__``
(a compiled frozen dataclass cannot be rebuilt attribute by attribute, and an immutable
value needs no copy).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mypy_extensions import mypyc_attr as mypyc_attr
else:
    def mypyc_attr(*args: Any, **kwargs: Any) -> Any:
        return lambda cls: cls
