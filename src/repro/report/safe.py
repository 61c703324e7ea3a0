"""What the reports do with user-supplied strings: escape them, and keep every file they write in the folder.

Experiment names, ``relation.source``, spec and letter names, claim ids and paths come from the
user (a config, a claims file, MLflow tags).  :func:`md_escape` escapes one for generated Markdown (the
report's ``.md`` files, and the Markdown sections that the HTML page renders through
python-markdown, which passes raw HTML through); the HTML template autoescapes the rest.

:func:`file_stem` turns such a name into a safe file name, and :func:`inside` checks that a path
the report writes stays in its output folder and is no symlink; :func:`save_figure` draws a figure
to a fresh temporary file beside its target and renames it.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path
from typing import Any, Callable
from urllib.parse import quote

from repro.framework.io import OutputError, save_figure_atomic

#: Markdown's characters that make HTML, entities, links or code, and the escape of each.
_MD = {"\\": "\\\\", "&": "&amp;", "<": "&lt;", ">": "&gt;", "[": "\\[", "]": "\\]", "`": "\\`"}
_MD_RE = re.compile(r"[\\&<>\[\]`]")


def md_escape(value: Any, *, cell: bool = False) -> str:
    """``value`` as Markdown text that renders as itself: no HTML tag, entity, link, image or code span.

    ``<``, ``>`` and ``&`` become entities; ``\\``, ``[``, ``]`` and backticks are backslash-escaped;
    with ``cell=True`` (a table cell) also ``|``, and line breaks become spaces.
    """
    text = _MD_RE.sub(lambda m: _MD[m.group(0)], str(value))
    if cell:
        text = " ".join(text.replace("|", "\\|").splitlines())
    return text


def md_link(path: str) -> str:
    """A relative path as the target of a Markdown link or image (percent-quoted: no ``)``, space or ``<``)."""
    return quote(str(path), safe="/")


#: The characters a file name keeps; any other becomes ``_``.
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")
_MAX_STEM = 100


def file_stem(name: Any) -> str:
    """A file name made from a user's name: ``[A-Za-z0-9._-]`` only, no leading dot, at most 100 characters.

    A name that is already safe is kept as it is; any other gets the first 8 hex digits of its
    SHA-256 appended, so that ``a/b`` and ``a_b`` do not share a file.
    """
    text = str(name)
    stem = _UNSAFE.sub("_", text).lstrip(".") or "unnamed"
    if stem == text and len(stem) <= _MAX_STEM:
        return stem
    digest = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return f"{stem[:_MAX_STEM]}-{digest}"


def inside(folder: Path, path: Path) -> Path:
    """``path``, checked to lie inside ``folder`` (after resolving ``..`` and the links of its parents)
    and not to be a symlink itself.

    Raises
    ------
    OutputError
        Naming ``report.dir``, when the path leaves the folder or is a symlink.
    """
    folder, path = Path(folder), Path(path)
    root = folder.resolve()
    where = path.parent.resolve() / path.name
    if path.name in ("", ".", "..") or not where.is_relative_to(root):
        raise OutputError(f"the report file {path} lies outside the report folder {folder}; nothing was written "
                          "there", key="report.dir", fix="name the experiments and the report without '/' or '..'")
    if where.is_symlink():
        raise OutputError(f"the report file {path} is a symlink (to {os.readlink(where)}); the report does not "
                          "write through it", key="report.dir",
                          fix=f"remove the symlink {path}, or write the report elsewhere (--out, report.dir)")
    return path


def save_figure(folder: Path, path: Path, draw: Callable[[Path], None]) -> Path:
    """Draw a figure (``draw(tmp)``) to a fresh temporary file beside ``path`` and rename it there
    (:func:`repro.framework.io.save_figure_atomic`), ``path`` checked with :func:`inside` first."""
    inside(folder, path)
    save_figure_atomic(path, draw)
    return path


def write(folder: Path, path: Path, data: bytes) -> Path:
    """:func:`repro.framework.io.write_atomic` of ``path``, checked with :func:`inside` first."""
    from repro.framework.io import write_atomic

    write_atomic(inside(folder, path), data)
    return path


def md_code(value: Any) -> str:
    """``value`` as a Markdown code span, or as :func:`md_escape` text when it holds ``<``, ``>``, ``&`` or
    a backtick (so that the Markdown file holds no raw tag and no span that a backtick could end)."""
    text = " ".join(str(value).splitlines())
    return md_escape(text) if re.search(r"[<>&`]", text) else f"`{text}`"
