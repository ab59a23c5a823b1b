"""Small helpers shared by the project's command-line tools (ROS-free)."""
from __future__ import annotations


def comma_list(parser, text: str, allowed, what: str) -> list[str]:
    """Parse 'a,b,c' into a de-duplicated list of allowed values, or exit via parser.error naming --what."""
    items = [x.strip() for x in text.split(',') if x.strip()]
    bad = [x for x in items if x not in allowed]
    if bad or not items:
        parser.error(f'--{what}: unknown value(s) {bad}; expected a subset of {list(allowed)}')
    return list(dict.fromkeys(items))
