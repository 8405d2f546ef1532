"""Sphinx directives of the lammps-heap documentation.

``config-table SECTION``: the settings of one configuration section as a table (key,
default, meaning), made from the dataclass (lammps_heap.config.settings) when the
documentation is built, so that it cannot drift from the code. ``mermaid``: a diagram's
text (GitHub draws the Markdown sources' diagrams; no JavaScript here).
"""

from __future__ import annotations

import re
from dataclasses import fields

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective


class ConfigTable(SphinxDirective):
    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        from lammps_heap.config.settings import (
            ALTERNATIVE_KEYS,
            SECTIONS,
            setting_default,
            setting_docs,
        )

        section = self.arguments[0]
        if section not in SECTIONS:
            raise self.error(f"no configuration section {section!r}")
        docs = setting_docs(section)
        names = [f.name for f in fields(SECTIONS[section])]
        names += [k for s, k in sorted(ALTERNATIVE_KEYS) if s == section]
        undocumented = [n for n in names if n not in docs]
        if undocumented:
            raise self.error(f"[{section}] settings without a docstring line: {undocumented}")
        rows = ["| key | default | meaning |", "| --- | --- | --- |"]
        for name in names:
            rows.append(
                f"| `{name}` | `{setting_default(section, name)}` | {_markdown(docs[name])} |"
            )
        node = nodes.section()
        self.state.nested_parse(StringList(rows), self.content_offset, node)
        return list(node.children)  # the caller's parser (MyST) reads the Markdown table


def _markdown(text: str) -> str:
    """Docstring text in a Markdown table cell: ``literals`` stay code, stray markup is
    escaped."""
    out = []
    for k, part in enumerate(text.split("``")):
        if k % 2:
            out.append(f"``{part}``")
        else:
            for char in "*_|<[":
                part = part.replace(char, "\\" + char)
            out.append(part)
    return "".join(out)


class Mermaid(SphinxDirective):
    """A Mermaid diagram (GitHub draws it in the Markdown sources): shown as its text."""

    has_content = True

    def run(self) -> list[nodes.Node]:
        text = "\n".join(self.content)
        return [nodes.literal_block(text, text)]


_ENTRY = re.compile(r"^(\w+(?:, \w+)*): (.*)$")


def plain_docstring(app, what, name, obj, options, lines: list[str]) -> None:
    """The package's docstrings are written as plain text: a line continued by deeper-
    indented lines (not after a blank line or ``::``) is one line, and a run of
    ``name: text`` lines (the settings of a configuration section, the fields of a result)
    becomes a list."""
    out: list[str] = []
    literal = False
    for line in lines:
        indent = len(line) - len(line.lstrip())
        if not line.strip():
            out.append(line)
            continue
        prev = out[-1] if out else ""
        prev_indent = len(prev) - len(prev.lstrip())
        if literal and indent > 0:
            out.append(line)
            continue
        literal = False
        if prev.strip() and not prev.rstrip().endswith("::") and indent > prev_indent:
            out[-1] = prev.rstrip() + " " + line.strip()
        else:
            out.append(line)
        if line.rstrip().endswith("::"):
            literal = True
    entries = [k for k, line in enumerate(out) if _ENTRY.match(line)]
    if len(entries) >= 2:
        for k in entries:
            m = _ENTRY.match(out[k])
            keys = ", ".join(f"``{key.strip()}``" for key in m.group(1).split(","))
            out[k] = f"* {keys}: {m.group(2)}"
        for k in reversed(entries):  # a list needs a blank line before and after it
            if k > 0 and out[k - 1].strip() and not out[k - 1].startswith("* "):
                out.insert(k, "")
        last = max(k for k, line in enumerate(out) if line.startswith("* "))
        if last + 1 < len(out) and out[last + 1].strip():
            out.insert(last + 1, "")
    lines[:] = out


def setup(app):
    app.connect("autodoc-process-docstring", plain_docstring)
    app.add_directive("config-table", ConfigTable)
    app.add_directive("mermaid", Mermaid)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
