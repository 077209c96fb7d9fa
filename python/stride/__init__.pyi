from typing import Any, Callable, Iterable, List, Optional, Union

from ._stride import *  # noqa: F401,F403
from ._stride import Solution

def solve_many(
    scenarios: Iterable[Any],
    jobs: Optional[int] = None,
    progress: Union[bool, Callable[[int, int], Any], None] = None,
    **solve_kwargs: Any,
) -> List[Solution]: ...
