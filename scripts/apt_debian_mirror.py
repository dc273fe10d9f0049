#!/usr/bin/env python3
"""Print the Debian archive this machine's apt is configured with, read as apt reads it: the deb822 ``*.sources``
stanzas and the one-line ``*.list`` entries under /etc/apt, the entry of type ``deb`` whose suite is the release's
own (not ``-security``, ``-updates`` or ``-backports``) with the ``main`` component. Exit 1, saying so, if none is."""

from __future__ import annotations

import glob
import sys

ETC_APT = "/etc/apt"


def _deb822_entries(text: str):
    for stanza in text.split("\n\n"):
        fields: dict[str, str] = {}
        for line in stanza.splitlines():
            if line.startswith("#") or ":" not in line or line[:1].isspace():
                continue
            key, value = line.split(":", 1)
            fields[key.strip().lower()] = value.strip()
        if fields.get("enabled", "yes").lower() == "no":
            continue
        for uri in fields.get("uris", "").split():
            yield fields.get("types", "").split(), uri, fields.get("suites", "").split(), fields.get("components", "").split()


def _one_line_entries(text: str):
    for line in text.splitlines():
        words = line.split("#", 1)[0].split()
        if len(words) >= 4 and words[0] == "deb":
            if words[1].startswith("["):  # options: [arch=… signed-by=…]
                while words and not words[0].endswith("]"):
                    words.pop(0)
                words = ["deb", *words[1:]] if words else []
            if len(words) >= 4:
                yield ["deb"], words[1], [words[2]], words[3:]


def debian_mirror(release: str) -> str | None:
    entries = []
    for path in sorted(glob.glob(f"{ETC_APT}/sources.list.d/*.sources")):
        entries += _deb822_entries(open(path, encoding="utf-8").read())
    for path in [f"{ETC_APT}/sources.list", *sorted(glob.glob(f"{ETC_APT}/sources.list.d/*.list"))]:
        try:
            entries += _one_line_entries(open(path, encoding="utf-8").read())
        except FileNotFoundError:
            continue
    for types, uri, suites, components in entries:
        if "deb" in types and release in suites and "main" in components:
            return uri
    return None


if __name__ == "__main__":
    release = sys.argv[1] if len(sys.argv) > 1 else "bookworm"
    mirror = debian_mirror(release)
    if mirror is None:
        sys.exit(f"no apt source for Debian {release} main under {ETC_APT} (set DEBIAN_MIRROR to the archive to use)")
    print(mirror)
