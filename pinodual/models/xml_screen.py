"""The markup screen of URDF text: no DOCTYPE, no entity or other markup declaration.

URDF never needs a document type declaration, and an internal DTD lets a file
define entities that a parser expands (into names, into megabytes). The text
is scanned as XML is tokenised: comments (``<!-- ... -->``), processing
instructions (``<? ... ?>``), CDATA sections and tags (with quoted attribute
values) are skipped as wholes, so a ``<!--`` inside a processing instruction
or an attribute hides nothing. Any other ``<!`` is a markup declaration and is
refused, as are unterminated comments, instructions and sections.
"""

from __future__ import annotations

__all__ = ["markup_declaration"]

_SKIPPED = (("<!--", "-->", "comment"), ("<?", "?>", "processing instruction"),
            ("<![CDATA[", "]]>", "CDATA section"))


def _tag_end(xml: str, start: int) -> int:
    """Index just after the ``>`` that closes the tag opened at ``start`` (quotes honoured)."""
    quote = ""
    for k in range(start + 1, len(xml)):
        c = xml[k]
        if quote:
            if c == quote:
                quote = ""
        elif c in "\"'":
            quote = c
        elif c == ">":
            return k + 1
    return len(xml)


def markup_declaration(xml: str) -> str | None:
    """What in ``xml`` a URDF must not hold, as a phrase, or None when it holds none.

    Returns, for example, ``"a DOCTYPE declaration at character 12"``,
    ``"an ENTITY declaration at character 40"`` or ``"an unterminated comment at
    character 3"``.
    """
    i = 0
    while True:
        j = xml.find("<", i)
        if j < 0:
            return None
        for opening, closing, what in _SKIPPED:
            if xml.startswith(opening, j):
                k = xml.find(closing, j + len(opening))
                if k < 0:
                    return f"an unterminated {what} at character {j}"
                i = k + len(closing)
                break
        else:
            if xml.startswith("<!", j):
                word = xml[j + 2:j + 12].lstrip().split(None, 1)
                name = word[0].upper() if word else ""
                name = "".join(ch for ch in name if ch.isalpha())
                if name not in ("DOCTYPE", "ENTITY", "ELEMENT", "ATTLIST", "NOTATION"):
                    return f"a markup declaration at character {j}"
                article = "an" if name[0] in "AEIOU" else "a"
                return f"{article} {name} declaration at character {j}"
            i = _tag_end(xml, j)
