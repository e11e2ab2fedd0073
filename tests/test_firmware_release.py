"""``make -C firmware release``: one HEX file per baud rate and a SHA256SUMS that matches them.

The build reuses the SDCC pic16 toolchain cached outside the clone (firmware/toolchain/README.md: the
``make test`` firmware step builds it in CI) and the per-baud build folders, so it never rebuilds SDCC; three
firmware builds take seconds to a minute. Also checks that each file carries the version line VER answers,
with the git revision the build was made from.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.helpers import REPO, missing

FIRMWARE = REPO / "firmware"
RELEASE = FIRMWARE / "build" / "release"
BAUDS = (115200, 38400, 9600)

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]


def toolchain_dir() -> Path:
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(os.environ.get("ARM_TOOLCHAIN_DIR") or Path(cache) / "armconsole" / "sdcc-pic16-4.2.0")


def flash_bytes(hex_file: Path) -> bytes:
    """The program memory an Intel HEX file writes (below the config words), as one byte string."""
    memory = bytearray(0x8000)
    upper = 0
    for line in hex_file.read_text().split():
        count, address, kind = int(line[1:3], 16), int(line[3:7], 16), int(line[7:9], 16)
        if kind == 4:
            upper = int(line[9:13], 16) << 16
        elif kind == 0 and upper + address < len(memory):
            memory[upper + address:upper + address + count] = bytes.fromhex(line[9:9 + 2 * count])
    return bytes(memory)


def git_revision() -> str:
    try:
        out = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True)
    except FileNotFoundError:
        return "unknown"
    return out.stdout.strip()[:8] if out.returncode == 0 and out.stdout.strip() else "unknown"


def test_release_writes_hex_files_whose_checksums_match_sha256sums():
    if not (toolchain_dir() / "bin" / "sdcc").exists():
        missing("the cached SDCC pic16 toolchain (make -C firmware toolchain)")
    for tool in ("make", "gpasm", "gplink", "sha256sum"):
        if shutil.which(tool) is None:
            missing(f"the tool {tool!r}")
    result = subprocess.run(["make", "-C", str(FIRMWARE), "--no-print-directory", "release"],
                            capture_output=True, text=True, timeout=850)
    assert result.returncode == 0, f"make release failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"

    sums = dict(reversed(line.split()) for line in (RELEASE / "SHA256SUMS").read_text().splitlines())
    assert sorted(sums) == sorted(f"armfw-{baud}.hex" for baud in BAUDS)
    for name, digest in sums.items():
        assert hashlib.sha256((RELEASE / name).read_bytes()).hexdigest() == digest, name
    assert (RELEASE / "FLASHING.md").read_text() == (FIRMWARE / "FLASHING.md").read_text()

    images = {baud: flash_bytes(RELEASE / f"armfw-{baud}.hex") for baud in BAUDS}
    assert len(set(images.values())) == 3  # the baud rate is compiled in: three different programs
    revision = git_revision().encode()
    for baud, image in images.items():
        assert b"ARMFW " in image and revision + b"\0" in image, f"{baud}: VER says ARMFW ...+{revision!r}"
