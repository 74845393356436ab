"""Check the built wheel and sdist (``python .ci/check_dist.py DIST``): the files a user
and a packager need are inside, the metadata carries the licence and citation facts.
Exit status 1 with the list of problems otherwise."""

from __future__ import annotations

import sys
import tarfile
import zipfile
from pathlib import Path


def main(dist: Path) -> int:
    problems: list[str] = []
    (wheel,) = dist.glob("moprl-*.whl")
    (sdist,) = dist.glob("moprl-*.tar.gz")
    names = zipfile.ZipFile(wheel).namelist()
    info = next(n for n in names if n.endswith(".dist-info/METADATA"))
    metadata = zipfile.ZipFile(wheel).read(info).decode()
    for needed in ("moprl/__init__.py", "moprl/__main__.py", "moprl/py.typed",
                   "moprl/world/maps/four-rooms.toml", "moprl/world/maps/nine-rooms.toml",
                   "moprl/cli/__init__.py", "moprl/domains/rooms.py",
                   "moprl/experiments/report_assets/template.html",
                   "moprl/experiments/report_assets/report.js",
                   "moprl/experiments/report_assets/report.css"):
        if needed not in names:
            problems.append(f"wheel lacks {needed}")
    if not any(n.endswith(".dist-info/licenses/LICENSE") for n in names):
        problems.append("wheel carries no LICENSE")
    if any("/tests/" in n or n.startswith("tests/") for n in names):
        problems.append("wheel carries the tests")
    for line in ("License-Expression: MIT", "Classifier: Operating System :: POSIX",
                 "Requires-Python: >=3.11", "Provides-Extra: learn", "Project-URL: Thesis"):
        if line not in metadata:
            problems.append(f"wheel METADATA lacks {line!r}")
    with tarfile.open(sdist) as archive:
        members = [m.split("/", 1)[1] for m in archive.getnames() if "/" in m]
    for needed in ("LICENSE", "README.md", "CHANGELOG.md", "CITATION.cff", "mkdocs.yml",
                   "pyproject.toml", "tests/conftest.py", "tests/test_package.py",
                   "docs/design.md", "docs/tutorial.md", "docs/examples/corridor.py",
                   "docs/_ext/sphinx_roles.py",
                   "docs/report-schema.json",
                   "benchmarks/README.md", "src/moprl/world/maps/four-rooms.toml"):
        if needed not in members:
            problems.append(f"sdist lacks {needed}")
    tests = sum(m.startswith("tests/") and m.endswith(".py") for m in members)
    if tests < 40:
        problems.append(f"sdist holds only {tests} test files")
    for p in problems:
        print(f"check_dist: {p}", file=sys.stderr)
    if not problems:
        print(f"check_dist: {wheel.name} ({len(names)} files), {sdist.name} "
              f"({len(members)} files, {tests} test files): ok")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
