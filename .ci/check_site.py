"""Fail when a built documentation page shows a raw Sphinx role (docs/design.md).

Usage: python .ci/check_site.py SITE_DIR. The API reference's docstrings keep Sphinx
roles (``:class:`Domain```) that docs/_ext/sphinx_roles.py turns into links at build
time; a role that reaches a page (the extension not loaded, a new role kind, a page
written by hand) appears as ``:class:<code>Domain</code>`` and is reported here.
"""

from __future__ import annotations

import html
import re
import sys
from pathlib import Path

#: A role that reached a page: its target became code, the role's name stayed text. (A
#: role quoted on purpose, inside a code span as in docs/design.md, keeps its backticks
#: inside the code element and is not matched.)
RAW = re.compile(r":(?:py:)?(?:class|func|mod|meth|attr|data|exc|obj|const):<code>")


def main(site: Path) -> int:
    pages = sorted(site.rglob("*.html"))
    if not pages:
        print(f"check_site: no HTML pages under {site}", file=sys.stderr)
        return 2
    bad = 0
    for page in pages:
        text = page.read_text(encoding="utf-8")
        for match in RAW.finditer(text):
            line = text.count("\n", 0, match.start()) + 1
            around = html.unescape(re.sub(r"<[^>]+>", "", text[match.start():match.start() + 80]))
            print(f"{page.relative_to(site)}:{line}: raw role {around!r}", file=sys.stderr)
            bad += 1
    print(f"check_site: {len(pages)} pages, {bad} raw roles")
    return 1 if bad else 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(Path(sys.argv[1])))
