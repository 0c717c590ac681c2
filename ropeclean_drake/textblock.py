"""A generated block of a text file (the README, a docs page): the text from a begin marker to an
end marker, written by the command that computes it; the rest of the file is left as it is."""

from __future__ import annotations

from pathlib import Path


def block_text(path, begin: str, end: str, what: str = "") -> str:
    """The file's text, if it has a block ``begin`` ... ``end`` to write (else a ValueError that
    names the file, the block and its markers)."""
    page = Path(path)
    if not page.is_file():
        raise ValueError(f"no such file {str(page)!r}")
    text = page.read_text()
    start = text.find(begin)
    if start < 0 or text.find(end, start) < 0:
        raise ValueError(f"{page} has no {what + ' ' if what else ''}block {begin!r} ... {end!r} to write")
    return text


def replace_block(path, begin: str, end: str, block: str, what: str = "") -> None:
    """Replace the file's block, markers included, by ``block`` (which carries the markers again)."""
    text = block_text(path, begin, end, what)
    start = text.find(begin)
    stop = text.find(end, start) + len(end)
    Path(path).write_text(text[:start] + block + text[stop:])
