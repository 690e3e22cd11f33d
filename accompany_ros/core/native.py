"""mypyc's class markers (:mod:`accompany_ros._compiled`) without needing mypy_extensions
at run time: mypyc reads them from the source; run as plain Python they do nothing.

The step's stateful classes carry ``@mypyc_attr(serializable=True,
allow_interpreted_subclasses=True)`` so that ``copy.deepcopy`` (the Table 4 trials'
snapshots) copies them compiled as it does plain; its small frozen value types carry
``@mypyc_attr(native_class=False)`` (a compiled frozen dataclass cannot be deep-copied).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mypy_extensions import mypyc_attr as mypyc_attr
else:
    def mypyc_attr(*args: Any, **kwargs: Any) -> Any:
        return lambda cls: cls
