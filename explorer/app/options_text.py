"""Options typed in the app: ``"threshold=1.0, max_iter=500, loss='huber'"`` -> dict."""

from __future__ import annotations

import ast

MAX_OPTIONS_CHARS = 4000
MAX_ITEM_CHARS = 1000
_CLOSING = {"(": ")", "[": "]", "{": "}"}


def split_items(text: str) -> list[str]:
    """``text`` cut at the commas outside brackets and quotes (one pass, linear time)."""
    items, start, stack, quote = [], 0, [], None
    for i, ch in enumerate(text):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in _CLOSING:
            stack.append(_CLOSING[ch])
        elif stack and ch == stack[-1]:
            stack.pop()
        elif ch == "," and not stack:
            items.append(text[start:i])
            start = i + 1
    items.append(text[start:])
    return items


def _value(text: str):
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError):
        return text  # a bare word is a string
    except (RecursionError, MemoryError):
        raise ValueError(f"options: {text[:40]!r}... is nested too deeply") from None


def parse_options(text: str) -> dict:
    """``"threshold=1.0, max_iter=500, loss='huber'"`` -> dict; values are Python literals
    (a bare word is a string). ``ValueError`` on a malformed item, an item longer than
    :data:`MAX_ITEM_CHARS` or a text longer than :data:`MAX_OPTIONS_CHARS`."""
    out = {}
    text = (text or "").strip()
    if len(text) > MAX_OPTIONS_CHARS:
        raise ValueError(f"options: {len(text)} characters, more than {MAX_OPTIONS_CHARS}")
    if not text:
        return out
    for item in split_items(text):
        if not item.strip():
            continue
        if len(item) > MAX_ITEM_CHARS:
            raise ValueError(f"options: {item.strip()[:40]!r}... is longer than {MAX_ITEM_CHARS} characters")
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise ValueError(f"options: {item.strip()!r} is not key=value")
        out[key] = _value(value.strip())
    return out
