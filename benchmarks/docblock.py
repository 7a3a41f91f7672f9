"""Write a benchmark's printed tables into the generated block of a Markdown document.

A block is delimited by ``<!-- begin generated: NAME -->`` and ``<!-- end generated: NAME -->``; its
text is replaced by the tables (as a code block), the command that made them, the date and the
machine.  Timing figures depend on the machine and its load, so the block says where they come from
rather than claiming them in prose.
"""
from __future__ import annotations

import datetime
import os
import platform
from pathlib import Path


def replace_block(doc: Path, name: str, text: str, command: str) -> None:
    begin, end = f"<!-- begin generated: {name} -->", f"<!-- end generated: {name} -->"
    src = doc.read_text()
    if begin not in src or end not in src:
        raise SystemExit(f"{doc}: no block {begin} ... {end} to write into")
    head, rest = src.split(begin, 1)
    _, tail = rest.split(end, 1)
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    body = (f"\n`{command}`, {when}, {platform.python_implementation()} {platform.python_version()}, "
            f"{os.cpu_count()} cores, load {load:.1f} when it ended:\n\n```\n{text}\n```\n")
    tmp = doc.with_name(doc.name + ".tmp")
    tmp.write_text(head + begin + body + end + tail)
    os.replace(tmp, doc)
