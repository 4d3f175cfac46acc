"""An XML document as a small tree whose every element knows its line, so that an importer can
refuse what it cannot represent by naming the element and where it is (built with
:mod:`xml.parsers.expat`, which reports positions; :mod:`xml.etree.ElementTree` keeps none)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator
from xml.parsers import expat

__all__ = ["Node", "Document", "parse", "XmlError", "local"]


class XmlError(ValueError):
    """Text that is not well-formed XML (the message names the source, line and column)."""


@dataclass
class Node:
    """One element: ``tag`` in Clark notation (``{uri}local``), attributes (namespaced ones as
    ``{uri}name``), children in document order, character data, and the line it starts on."""

    tag: str
    attrib: dict[str, str]
    line: int
    children: list["Node"] = field(default_factory=list)
    text: str = ""

    @property
    def name(self) -> str:
        """The local name (``Component`` for ``{...ssd}Component``)."""
        return local(self.tag)

    @property
    def ns(self) -> str:
        """The namespace URI ('' for none)."""
        return self.tag[1:].partition("}")[0] if self.tag.startswith("{") else ""

    def get(self, key: str, default: str | None = None) -> str | None:
        return self.attrib.get(key, default)

    def find(self, tag: str) -> "Node | None":
        """The first child with this tag, or None."""
        for c in self.children:
            if c.tag == tag:
                return c
        return None

    def findall(self, tag: str) -> list["Node"]:
        return [c for c in self.children if c.tag == tag]

    def iter(self) -> Iterator["Node"]:
        """This element and every descendant, depth first."""
        yield self
        for c in self.children:
            yield from c.iter()


@dataclass
class Document:
    """The root element and every processing instruction ``(target, data, line)``, in document order."""

    root: Node
    instructions: list[tuple[str, str, int]]


def local(tag: str) -> str:
    """``Component`` for ``{uri}Component``."""
    return tag.rpartition("}")[2]


def parse(data: bytes, source: str) -> Document:
    """Parse ``data``; raise :class:`XmlError` naming ``source``, the line and the column.

    DTDs and entity declarations are refused (an importer reads files from anyone: no entity
    expansion, no external fetch).
    """
    p = expat.ParserCreate(namespace_separator=" ")
    stack: list[Node] = []
    roots: list[Node] = []
    pis: list[tuple[str, str, int]] = []

    def clark(name: str) -> str:
        uri, sep, loc = name.partition(" ")
        return f"{{{uri}}}{loc}" if sep else name

    def start(name, attrs):
        node = Node(clark(name), {clark(k): v for k, v in attrs.items()}, p.CurrentLineNumber)
        if stack:
            stack[-1].children.append(node)
        else:
            roots.append(node)
        stack.append(node)

    def end(name):
        stack.pop()

    def chars(text):
        if stack:
            stack[-1].text += text

    def pi(target, data):
        pis.append((target, data, p.CurrentLineNumber))

    def no_dtd(*args):
        raise XmlError(f"{source}: line {p.CurrentLineNumber}: a document type declaration (DTD) is not "
                       f"accepted; remove it")

    p.StartElementHandler = start
    p.EndElementHandler = end
    p.CharacterDataHandler = chars
    p.ProcessingInstructionHandler = pi
    p.StartDoctypeDeclHandler = no_dtd
    p.EntityDeclHandler = no_dtd
    try:
        p.Parse(data, True)
    except expat.ExpatError as exc:
        raise XmlError(f"{source}: not well-formed XML: {expat.ErrorString(exc.code)} at line "
                       f"{exc.lineno}, column {exc.offset + 1}") from None
    if not roots:
        raise XmlError(f"{source}: no root element")
    return Document(roots[0], pis)
