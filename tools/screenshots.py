"""Write the SVG screenshots in docs/screenshots: ``python tools/screenshots.py [FOLDER]``.

Each is ``App.save_screenshot`` of the real app on the sample picture
(console/tui/sample.py), so the images are reproducible and show every panel
filled in. Regenerate them after a visible change to the TUI.
"""

from __future__ import annotations

import asyncio
import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# Run as a script (python tools/x.py), the repository is not on the path: use this checkout's console.
sys.path.insert(0, str(REPO))

#: file name -> (terminal size, theme, keys pressed before the shot, e-stopped)
SHOTS = {
    "console-80x24.svg": ((80, 24), "dark", (), False),
    "console-120x40.svg": ((120, 40), "dark", (), False),
    "console-light.svg": ((100, 30), "light", (), False),
    "console-high-contrast-estop.svg": ((100, 30), "high-contrast", (), True),
    "pose-editor.svg": ((100, 30), "dark", ("p",), False),
    "help.svg": ((100, 50), "dark", ("f1",), False),
}


async def shoot(folder: Path) -> list[Path]:
    from console.config import Config
    from console.tui.app import ArmConsoleApp
    from console.tui.sample import SAMPLE_EVENTS, sample_engine

    written = []
    for name, (size, theme, keys, estopped) in SHOTS.items():
        config = Config()
        config.poses.file = str(Path(tempfile.mkdtemp()) / "poses.toml")
        engine = sample_engine(config)
        if estopped:
            engine.state.estopped, engine.state.moving = True, False
        app = ArmConsoleApp(engine, start_engine=False, demo=False, theme=theme)
        for event in SAMPLE_EVENTS:
            app.engine_event(event)
        async with app.run_test(size=size) as pilot:
            await pilot.pause(0.6)  # the footer fills in its keys a moment after the first frame
            if keys:
                await pilot.press(*keys)
                await pilot.pause(0.6)
            await pilot.wait_for_scheduled_animations()
            written.append(Path(app.save_screenshot(name, str(folder))))
    return written


def main() -> int:
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "docs" / "screenshots"
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["XDG_CONFIG_HOME"] = os.environ["XDG_DATA_HOME"] = tmp  # no user themes
        for path in asyncio.run(shoot(folder)):
            print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
